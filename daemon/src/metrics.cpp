// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/metrics.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <utility>

namespace joule::daemon {
namespace {

// The CiA 402 states as label values.
constexpr std::array<std::pair<drives::State, const char*>, 8> kStates{{
    {drives::State::kNotReadyToSwitchOn, "not_ready_to_switch_on"},
    {drives::State::kSwitchOnDisabled, "switch_on_disabled"},
    {drives::State::kReadyToSwitchOn, "ready_to_switch_on"},
    {drives::State::kSwitchedOn, "switched_on"},
    {drives::State::kOperationEnabled, "operation_enabled"},
    {drives::State::kQuickStopActive, "quick_stop_active"},
    {drives::State::kFaultReactionActive, "fault_reaction_active"},
    {drives::State::kFault, "fault"},
}};

// A float as the text format wants it (Go's ParseFloat reads it back): shortest round trip.
std::string number(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char b[32];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(b, sizeof b, "%.*g", digits, v);
    if (std::strtod(b, nullptr) == v) break;
  }
  return b;
}

class Writer {
 public:
  void family(const char* name, const char* type, const char* help) {
    out_ += "# HELP ";
    out_ += name;
    out_ += ' ';
    out_ += help;
    out_ += "\n# TYPE ";
    out_ += name;
    out_ += ' ';
    out_ += type;
    out_ += '\n';
  }
  // `labels` is the inside of the braces, already escaped (empty: none).
  void sample(const std::string& name, const std::string& labels, const std::string& value) {
    out_ += name;
    if (!labels.empty()) out_ += '{' + labels + '}';
    out_ += ' ';
    out_ += value;
    out_ += '\n';
  }
  void sample(const std::string& name, const std::string& labels, double value) { sample(name, labels, number(value)); }
  void sample(const std::string& name, const std::string& labels, std::uint64_t value) {
    sample(name, labels, std::to_string(value));
  }
  std::string take() { return std::move(out_); }

 private:
  std::string out_;
};

std::string label(const char* key, const std::string& value) {
  return std::string(key) + "=\"" + prometheus_label(value) + "\"";
}

}  // namespace

std::string prometheus_label(const std::string& value) {
  std::string out;
  out.reserve(value.size());
  for (const char c : value) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '"') {
      out += "\\\"";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

void Metrics::Histogram::add(double v) {
  if (!std::isfinite(v)) return;
  std::size_t k = 0;
  while (k < kErrorBuckets.size() && v > kErrorBuckets[k]) ++k;
  if (k < counts.size()) ++counts[k];  // above the last bound: only in +Inf (count)
  ++count;
  sum += v;
}

Metrics::Metrics(std::vector<std::string> axis_names, std::string bus_name)
    : Metrics(std::move(axis_names), std::vector<std::string>{std::move(bus_name)}) {}

Metrics::Metrics(std::vector<std::string> axis_names, std::vector<std::string> bus_names)
    : axes_(std::move(axis_names)), buses_(std::move(bus_names)), heartbeat_lost_(axes_.size(), 0) {}

void Metrics::count_move(const std::string& axis, const std::string& profile, const std::string& result,
                         double predicted_copper_j, double measured_copper_j, double predicted_electrical_j,
                         double measured_electrical_j) {
  ++moves_[{axis, profile, result}];
  if (result != "completed") return;
  // The electrical figure nets to near zero on a lowered load: its error is taken against the
  // larger of itself and the copper loss, as the energy tests do.
  if (predicted_copper_j > 0.0 && std::isfinite(measured_copper_j))
    copper_error_.add((measured_copper_j - predicted_copper_j) / predicted_copper_j);
  const double scale = std::max(std::abs(predicted_electrical_j), predicted_copper_j);
  if (scale > 0.0 && std::isfinite(measured_electrical_j) && std::isfinite(predicted_electrical_j))
    electrical_error_.add((measured_electrical_j - predicted_electrical_j) / scale);
}

void Metrics::count_heartbeat_lost(std::size_t axis) {
  if (axis < heartbeat_lost_.size()) ++heartbeat_lost_[axis];
}

namespace {

// What each axis's drive delivered and got back since jouled started.
void energy_families(Writer& w, const std::vector<std::string>& axes, const Status& s) {
  w.family("joule_energy_joules_total", "counter",
           "Energy the axis's drive delivered since jouled started, from its current and encoder feedback "
           "(mechanical and electrical: without what was returned).");
  for (std::size_t i = 0; i < axes.size() && i < s.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    const std::string axis = label("axis", axes[i]);
    w.sample("joule_energy_joules_total", axis + ",kind=\"copper\"", a.copper_j);
    w.sample("joule_energy_joules_total", axis + ",kind=\"mechanical\"", a.mechanical_j + a.mechanical_returned_j);
    w.sample("joule_energy_joules_total", axis + ",kind=\"electrical\"", a.electrical_j + a.electrical_returned_j);
    w.sample("joule_energy_joules_total", axis + ",kind=\"electrical_noregen\"", a.electrical_noregen_j);
  }
  w.family("joule_energy_returned_joules_total", "counter",
           "Energy that came back from the axis (a lowered load, braking): net = delivered - returned.");
  for (std::size_t i = 0; i < axes.size() && i < s.axes.size(); ++i) {
    const std::string axis = label("axis", axes[i]);
    w.sample("joule_energy_returned_joules_total", axis + ",kind=\"mechanical\"", s.axes[i].mechanical_returned_j);
    w.sample("joule_energy_returned_joules_total", axis + ",kind=\"electrical\"", s.axes[i].electrical_returned_j);
  }
}

// The real-time cycle: its wake-up latency, cycles and overruns.
void cycle_families(Writer& w, const Status& s) {
  w.family("joule_cycle_latency_seconds", "histogram", "Wake-up latency of the real-time cycle against its deadline.");
  const LatencyHistogram& lat = s.stats.latency;
  std::uint64_t below = 0;
  std::size_t bin = 0;
  for (const double edge : Metrics::kLatencyBuckets) {
    const auto edge_ns = static_cast<std::int64_t>(std::llround(edge * 1e9));
    for (; bin + 1 < LatencyHistogram::kBins && LatencyHistogram::upper_ns(bin) <= edge_ns; ++bin)
      below += lat.counts[bin];
    w.sample("joule_cycle_latency_seconds_bucket", "le=\"" + number(edge) + "\"", below);
  }
  w.sample("joule_cycle_latency_seconds_bucket", "le=\"+Inf\"", lat.total);
  w.sample("joule_cycle_latency_seconds_sum", "", static_cast<double>(lat.sum_ns) * 1e-9);
  w.sample("joule_cycle_latency_seconds_count", "", lat.total);

  w.family("joule_cycles_total", "counter", "Real-time cycles run.");
  w.sample("joule_cycles_total", "", s.stats.cycles);
  w.family("joule_cycle_overruns_total", "counter", "Cycles that started a whole SYNC period or more late.");
  w.sample("joule_cycle_overruns_total", "", s.stats.overruns);
}

// Per bus: frames, errors by kind, up.
void bus_families(Writer& w, const std::vector<std::pair<std::string, const Status*>>& per_bus) {
  w.family("joule_bus_frames_total", "counter", "CAN frames the real-time cycle sent (tx) and received (rx).");
  for (const auto& [bus, st] : per_bus) {
    w.sample("joule_bus_frames_total", bus + ",direction=\"rx\"", st->bus_stats.rx_frames);
    w.sample("joule_bus_frames_total", bus + ",direction=\"tx\"", st->bus_stats.tx_frames);
  }
  w.family("joule_bus_errors_total", "counter", "CAN bus errors and lost frames, per kind.");
  for (const auto& [bus, st] : per_bus) {
    const canopen::BusStats& b = st->bus_stats;
    for (const auto& [kind, n] :
         {std::pair{"error_frame", b.error_frames}, std::pair{"bus_off", b.bus_off},
          std::pair{"error_passive", b.error_passive}, std::pair{"error_warning", b.error_warning},
          std::pair{"lost_arbitration", b.lost_arbitration}, std::pair{"tx_timeout", b.tx_timeouts},
          std::pair{"controller_problem", b.controller_problems}, std::pair{"rx_dropped", b.rx_dropped},
          std::pair{"tx_failed", b.tx_failed}}) {
      w.sample("joule_bus_errors_total", bus + ",kind=\"" + kind + "\"", n);
    }
  }
  w.family("joule_bus_up", "gauge", "1 while the CAN interface is up and not bus-off.");
  for (const auto& [bus, st] : per_bus)
    w.sample("joule_bus_up", bus, std::uint64_t{st->bus == BusState::kUp ? 1U : 0U});
}

// The CiA 402 state each axis's drive reports.
void drive_families(Writer& w, const std::vector<std::string>& axes, const Status& s) {
  w.family("joule_drive_state", "gauge", "1 for the CiA 402 state the axis's drive reports, 0 for the others.");
  for (std::size_t i = 0; i < axes.size() && i < s.axes.size(); ++i) {
    const std::string axis = label("axis", axes[i]);
    for (const auto& [state, name] : kStates)
      w.sample("joule_drive_state", axis + ",state=\"" + name + "\"",
               std::uint64_t{s.axes[i].state == state ? 1U : 0U});
  }
}

}  // namespace

std::string Metrics::render(const Status& s, const std::vector<const Status*>& buses) const {
  Writer w;
  energy_families(w, axes_, s);

  w.family("joule_moves_total", "counter", "Moves that ended, per axis, profile and result.");
  for (const auto& [key, n] : moves_) {
    const auto& [axis, profile, result] = key;
    w.sample("joule_moves_total", label("axis", axis) + "," + label("profile", profile) + "," + label("result", result),
             n);
  }

  w.family("joule_move_energy_error_ratio", "histogram",
           "(measured - predicted) / predicted energy of completed moves, copper and electrical.");
  for (const auto& [kind, h] : {std::pair{"copper", &copper_error_}, std::pair{"electrical", &electrical_error_}}) {
    std::uint64_t cumulative = 0;
    for (std::size_t k = 0; k < kErrorBuckets.size(); ++k) {
      cumulative += h->counts[k];
      w.sample("joule_move_energy_error_ratio_bucket",
               std::string("kind=\"") + kind + "\",le=\"" + number(kErrorBuckets[k]) + "\"", cumulative);
    }
    w.sample("joule_move_energy_error_ratio_bucket", std::string("kind=\"") + kind + "\",le=\"+Inf\"", h->count);
    w.sample("joule_move_energy_error_ratio_sum", std::string("kind=\"") + kind + "\"", h->sum);
    w.sample("joule_move_energy_error_ratio_count", std::string("kind=\"") + kind + "\"", h->count);
  }

  cycle_families(w, s);
  std::vector<std::pair<std::string, const Status*>> per_bus;
  for (std::size_t k = 0; k < buses_.size(); ++k)
    per_bus.emplace_back(label("bus", buses_[k]), buses.empty() ? &s : k < buses.size() ? buses[k] : nullptr);
  std::erase_if(per_bus, [](const auto& p) { return p.second == nullptr; });
  bus_families(w, per_bus);
  drive_families(w, axes_, s);
  if (!supplies_.empty()) {
    w.family("joule_dc_bus_energy_joules_total", "counter",
             "A shared supply's energy from its axes' summed measured power: drawn from it, returned to it, burnt in "
             "its brake resistor.");
    for (std::size_t d = 0; d < supplies_.size() && d < supply_totals_.count; ++d) {
      const SupplySums& t = supply_totals_.totals[d];
      const std::string l = label("dc_bus", supplies_[d]);
      w.sample("joule_dc_bus_energy_joules_total", l + ",kind=\"drawn\"", t.drawn_j);
      w.sample("joule_dc_bus_energy_joules_total", l + ",kind=\"returned\"", t.returned_j);
      w.sample("joule_dc_bus_energy_joules_total", l + ",kind=\"burnt\"", t.burnt_j);
    }
    w.family("joule_dc_bus_battery_joules", "gauge",
             "A shared supply's net energy since jouled started: drawn over its motoring efficiency less returned.");
    for (std::size_t d = 0; d < supplies_.size() && d < supply_totals_.count; ++d)
      w.sample("joule_dc_bus_battery_joules", label("dc_bus", supplies_[d]), supply_totals_.totals[d].battery_j);
  }
  w.family("joule_heartbeat_lost_total", "counter", "Times the axis's drive heartbeat was lost.");
  for (std::size_t i = 0; i < axes_.size(); ++i)
    w.sample("joule_heartbeat_lost_total", label("axis", axes_[i]), heartbeat_lost_[i]);
  return w.take();
}

std::error_code Metrics::write(const std::string& path, const Status& status,
                               const std::vector<const Status*>& buses) const {
  const std::string text = render(status, buses);
  const std::string tmp = path + ".tmp";  // the collector reads only *.prom
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return {errno, std::system_category()};
  std::size_t done = 0;
  int error = 0;
  for (int attempts = 0; done < text.size() && attempts < 1000; ++attempts) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error = n < 0 ? errno : ENOSPC;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (error == 0 && done < text.size()) error = EIO;
  if (::close(fd) != 0 && error == 0) error = errno;
  if (error == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) error = errno;
  if (error != 0) {
    (void)::unlink(tmp.c_str());
    return {error, std::system_category()};
  }
  return {};
}

}  // namespace joule::daemon
