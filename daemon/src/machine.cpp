// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/machine.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace joule::daemon {

Machine::Machine(std::vector<std::unique_ptr<Cycle>> cycles, const std::vector<std::vector<std::size_t>>& axes,
                 bool stop_all_on_fault)
    : stop_all_on_fault_(stop_all_on_fault) {
  if (cycles.empty() || cycles.size() != axes.size())
    throw std::invalid_argument("a machine needs one cycle and one axis list per bus");
  std::array<bool, kMaxAxes> used{};
  for (std::size_t b = 0; b < cycles.size(); ++b) {
    if (!cycles[b] || cycles[b]->axis_count() != axes[b].size())
      throw std::invalid_argument("bus " + std::to_string(b) + ": its cycle has another number of axes");
    Bus bus;
    bus.cycle = std::move(cycles[b]);
    bus.axes = axes[b];
    for (const std::size_t i : axes[b]) {
      if (i >= kMaxAxes || used[i]) throw std::invalid_argument("axis " + std::to_string(i) + " twice or out of range");
      used[i] = true;
      bus_of_[i] = b;
      bus.mask |= AxisMask{1} << i;
      ++axis_count_;
    }
    buses_.push_back(std::move(bus));
  }
  for (std::size_t i = 0; i < axis_count_; ++i) {
    if (!used[i]) throw std::invalid_argument("axis " + std::to_string(i) + " is on no bus");
  }
  for (auto& b : buses_) b.last = std::make_unique<Status>(b.cycle->status());
}

AxisMask Machine::local_mask(const Bus& b, AxisMask global) const noexcept {
  AxisMask local = 0;
  for (std::size_t j = 0; j < b.axes.size(); ++j) {
    if ((global & (AxisMask{1} << b.axes[j])) != 0) local |= AxisMask{1} << j;
  }
  return local;
}

void Machine::set_supplies(const std::vector<SupplySetup>& supplies) {
  if (supplies.size() > config::kMaxDcBuses)
    throw std::invalid_argument("at most " + std::to_string(config::kMaxDcBuses) + " dc buses");
  supplies_.clear();
  for (std::size_t d = 0; d < supplies.size(); ++d) {
    const SupplySetup& s = supplies[d];
    if (s.axes.empty()) throw std::invalid_argument("dc bus " + std::to_string(d) + " has no axis");
    Supply x;
    x.meter = SupplyMeter(static_cast<std::uint8_t>(d), s.regen_efficiency, s.motoring_efficiency, s.brake_resistor);
    bool first = true;
    for (const std::size_t axis : s.axes) {
      if (axis >= axis_count_)
        throw std::invalid_argument("dc bus " + std::to_string(d) + ": no axis " + std::to_string(axis));
      const std::size_t b = bus_of_[axis];
      const auto& list = buses_[b].axes;
      const auto local = static_cast<std::size_t>(std::find(list.begin(), list.end(), axis) - list.begin());
      x.members.emplace_back(b, local);
      // The anchor: the longest period, and of those the last stepped in a wake-up (the highest
      // index), so that the others' periods up to its instant are in when it settles.
      const auto p = buses_[b].cycle->period(), q = buses_[x.anchor].cycle->period();
      if (first || p > q || (p == q && b > x.anchor)) x.anchor = b;
      first = false;
    }
    const auto anchor_period = buses_[x.anchor].cycle->period();
    for (const auto& member : x.members) {
      Delay delay;
      const auto own = buses_[member.first].cycle->period();
      const double behind = static_cast<double>((anchor_period - own).count()) / static_cast<double>(own.count());
      delay.length = std::min<std::size_t>(delay.ring.size() - 1, static_cast<std::size_t>(std::llround(behind)));
      x.delays.push_back(delay);
    }
    supplies_.push_back(std::move(x));
  }
  SupplyStatus& st = supply_status_.back();
  st = SupplyStatus{};
  st.count = static_cast<std::uint8_t>(supplies_.size());
  supply_status_.publish();
}

// After bus `bus`'s cycle: its axes on a supply give this period's energy; a supply whose anchor
// this bus is then takes the sum of its axes' energies since its last period, on every bus.
void Machine::meter_supplies(std::size_t bus) noexcept {
  bool settled = false;
  for (Supply& s : supplies_) {
    for (std::size_t m = 0; m < s.members.size(); ++m) {
      const auto [b, j] = s.members[m];
      if (b != bus) continue;
      AxisController::SupplyShare share = buses_[b].cycle->take_supply_share(j);
      Delay& d = s.delays[m];
      if (d.length > 0) {  // the one `length` periods ago goes in, this one waits
        std::swap(share, d.ring[d.head]);
        d.head = (d.head + 1) % d.length;
      }
      s.meter.add(share.electrical_j, share.uncertainty_j);
    }
    if (s.anchor == bus) {
      bool busy = false;
      std::array<std::uint32_t, kMaxAxes> moves{};
      std::size_t n = 0;
      for (const auto& [b, j] : s.members) {
        const Cycle& c = *buses_[b].cycle;
        if (!c.axis_busy(j)) continue;
        busy = true;
        if (n < moves.size()) moves[n++] = c.axis_move_id(j);
      }
      const double period_s = std::chrono::duration<double>(buses_[bus].cycle->period()).count();
      SupplyWindow w;
      if (s.meter.settle(busy, moves.data(), n, period_s, w) && !windows_.push(w)) ++windows_dropped_;
      settled = true;
    }
  }
  if (!settled) return;
  SupplyStatus& st = supply_status_.back();
  st.count = static_cast<std::uint8_t>(supplies_.size());
  for (std::size_t d = 0; d < supplies_.size(); ++d) {
    st.totals[d] = supplies_[d].meter.totals();
    st.busy[d] = supplies_[d].meter.busy();
  }
  st.windows_dropped = windows_dropped_;
  supply_status_.publish();
}

const SupplyStatus& Machine::supply_status() noexcept {
  supply_copy_ = supply_status_.read();
  return supply_copy_;
}

void Machine::step(std::size_t bus, TimePoint now, TimePoint tick) noexcept {
  Bus& b = buses_[bus];
  b.cycle->step(now, tick);
  if (!supplies_.empty()) meter_supplies(bus);
  const std::uint64_t faults = b.cycle->faults();
  if (faults == b.faults_seen) return;
  b.faults_seen = faults;
  if (!stop_all_on_fault_) return;
  for (std::size_t other = 0; other < buses_.size(); ++other) {
    if (other != bus) buses_[other].cycle->stop_for_other_bus();
  }
}

bool Machine::shutdown_complete() const noexcept {
  return std::all_of(buses_.begin(), buses_.end(), [](const Bus& b) { return b.cycle->shutdown_complete(); });
}

bool Machine::submit(const Command& command) noexcept {
  const bool every_bus = command.type == Command::Type::kShutdown;
  for (const Bus& b : buses_) {
    if ((every_bus || (command.axes & b.mask) != 0) && !b.cycle->can_submit()) return false;
  }
  for (Bus& b : buses_) {
    if (!every_bus && (command.axes & b.mask) == 0) continue;
    Command part = command;
    part.axes = local_mask(b, command.axes);
    for (std::size_t j = 0; j < b.axes.size(); ++j) {
      part.profiles[j] = command.profiles[b.axes[j]];
      part.target_rad[j] = command.target_rad[b.axes[j]];
      part.limits[j] = command.limits[b.axes[j]];
      part.velocity_rad_s[j] = command.velocity_rad_s[b.axes[j]];
    }
    for (std::size_t j = b.axes.size(); j < kMaxAxes; ++j) part.profiles[j] = profiles::Profile{};
    (void)b.cycle->submit(part);  // it had room
  }
  return true;
}

bool Machine::next_event(Event& out) noexcept {
  std::size_t bus = 0;
  if (!take(next_event_bus_, out, bus, [](Cycle& c, Event& e) { return c.next_event(e); })) return false;
  out.bus = static_cast<std::uint8_t>(bus);
  return true;
}

bool Machine::next_trace(TraceSample& out) noexcept {
  std::size_t bus = 0;
  return take(next_trace_bus_, out, bus, [](Cycle& c, TraceSample& t) { return c.next_trace(t); });
}

void Machine::sample_axes(AxisMask axes) noexcept {
  for (Bus& b : buses_) b.cycle->sample_axes(local_mask(b, axes));
}

void Machine::assume_booted(TimePoint now) noexcept {
  for (Bus& b : buses_) b.cycle->assume_booted(now);
}

const Status& Machine::status() noexcept {
  Status& m = merged_;
  m = Status{};
  bool first = true;
  for (Bus& b : buses_) {
    *b.last = b.cycle->status();
    const Status& s = *b.last;
    for (std::size_t j = 0; j < b.axes.size(); ++j) m.axes[b.axes[j]] = s.axes[j];
    m.shutting_down = m.shutting_down || s.shutting_down;
    if (first || static_cast<int>(s.bus) > static_cast<int>(m.bus)) m.bus = s.bus;  // up < down < bus-off
    if (first) m.sync_source = s.sync_source;
    const CycleStats& x = s.stats;
    CycleStats& y = m.stats;
    if (first) {
      m.cycle = s.cycle;
      m.bus_stats = s.bus_stats;
      y = x;
    } else {
      m.cycle = std::min(m.cycle, s.cycle);
      y.cycles = std::min(y.cycles, x.cycles);
      y.overruns += x.overruns;
      y.late_cycles += x.late_cycles;
      y.skipped_periods += x.skipped_periods;
      y.worst_latency_ns = std::max(y.worst_latency_ns, x.worst_latency_ns);
      y.last_latency_ns = std::max(y.last_latency_ns, x.last_latency_ns);
      y.worst_work_ns = std::max(y.worst_work_ns, x.worst_work_ns);
      for (std::size_t k = 0; k < LatencyHistogram::kBins; ++k) y.latency.counts[k] += x.latency.counts[k];
      y.latency.total += x.latency.total;
      y.latency.sum_ns += x.latency.sum_ns;
      y.own_syncs += x.own_syncs;
      y.sync_worst_phase_ns = std::max(y.sync_worst_phase_ns, x.sync_worst_phase_ns);
      y.command_queue_full += x.command_queue_full;
      y.event_queue_full += x.event_queue_full;
      y.trace_dropped += x.trace_dropped;
      y.send_errors += x.send_errors;
      y.setpoint_range_errors += x.setpoint_range_errors;
      canopen::BusStats& bs = m.bus_stats;
      const canopen::BusStats& o = s.bus_stats;
      bs.tx_frames += o.tx_frames;
      bs.rx_frames += o.rx_frames;
      bs.tx_retries += o.tx_retries;
      bs.tx_failed += o.tx_failed;
      bs.rx_dropped += o.rx_dropped;
      bs.error_frames += o.error_frames;
      bs.bus_off += o.bus_off;
      bs.error_passive += o.error_passive;
      bs.error_warning += o.error_warning;
      bs.lost_arbitration += o.lost_arbitration;
      bs.tx_timeouts += o.tx_timeouts;
      bs.controller_problems += o.controller_problems;
    }
    first = false;
  }
  m.axis_count = static_cast<std::uint8_t>(axis_count_);
  return m;
}

}  // namespace joule::daemon
