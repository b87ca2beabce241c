// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/cycle.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <string>

namespace joule::daemon {
namespace {

// How long shutdown waits for the drives to leave Operation Enabled.
constexpr std::chrono::milliseconds kShutdownDisableTimeout{1000};

}  // namespace

Cycle::Cycle(canopen::Bus& bus, const CycleSetup& setup, bool trace)
    : period_(setup.period),
      master_(bus, this, setup.sync_counter),
      trace_enabled_(trace),
      bus_(bus, setup),
      kernel_sync_(setup.kernel_sync) {
  if (setup.axes.empty()) throw std::invalid_argument("the cycle needs at least one axis");
  if (setup.axes.size() > kMaxAxes) {
    throw std::invalid_argument("at most " + std::to_string(kMaxAxes) + " axes, got " +
                                std::to_string(setup.axes.size()));
  }
  if (period_ <= std::chrono::nanoseconds::zero()) throw std::invalid_argument("the cycle period must be positive");
  axes_.reserve(setup.axes.size());
  for (const AxisSetup& s : setup.axes) {
    axes_.emplace_back(axes_.size(), s, period_, static_cast<AxisPort&>(*this));
    master_.add_node(s.node, {}, s.heartbeat_timeout);
  }
  status_.back().axis_count = static_cast<std::uint8_t>(axes_.size());
}

double Cycle::dt() const noexcept { return std::chrono::duration<double>(period_).count(); }

// Once per cycle, after its sends: the interface down or the controller bus-off ends every move
// with a named reason; the return is reported too.
void Cycle::update_bus_state() noexcept {
  const std::optional<BusState> next = bus_.update();
  if (!next) return;
  Event e{};
  e.type = Event::Type::kBusChanged;
  e.bus_state = *next;
  emit(e);
  if (*next != BusState::kUp) {
    ++faults_;
    cancel_pending(Reason::kBusDown, ~AxisMask{0});
    for (AxisController& a : axes_) a.end_move(MoveResult::kFault, Reason::kBusDown);
  }
}

bool Cycle::submit(const Command& command) noexcept { return commands_.push(command); }

namespace {
// Reports may be dropped under a flood (and are counted); outcomes never are.
bool report(Event::Type t) noexcept {
  using T = Event::Type;
  return t == T::kEmcy || t == T::kFeedbackRejected || t == T::kGarbageState || t == T::kLeftEnabled ||
         t == T::kOtherMaster;
}
}  // namespace

void Cycle::emit(const Event& event) noexcept {
  if (report(event.type)) {
    if (events_.size() >= kReportRoom || !events_.push(event)) ++stats_.event_queue_full;
    return;
  }
  flush_backlog();
  if (backlog_count_ == 0 && events_.push(event)) return;
  if (backlog_count_ < backlog_.size()) {
    backlog_[backlog_count_++] = event;
  } else {
    ++stats_.event_queue_full;  // only if the worker took nothing for 64 outcomes on
  }
}

void Cycle::flush_backlog() noexcept {
  std::size_t sent = 0;
  while (sent < backlog_count_ && events_.push(backlog_[sent])) ++sent;
  if (sent == 0) return;
  std::copy(backlog_.begin() + static_cast<std::ptrdiff_t>(sent),
            backlog_.begin() + static_cast<std::ptrdiff_t>(backlog_count_), backlog_.begin());
  backlog_count_ -= sent;
}

AxisController* Cycle::axis_of(canopen::NodeId node) noexcept {
  for (AxisController& a : axes_) {
    if (a.node() == node) return &a;
  }
  return nullptr;
}

void Cycle::assume_booted(TimePoint now) noexcept {
  for (const AxisController& a : axes_) master_.nmt().assume_heard(a.node(), now);
}

void Cycle::OnFrame(const canopen::ReceivedFrame& frame) noexcept {
  const canopen::Frame& f = frame.frame;
  // A SYNC here is jouled's only when the kernel produces it (a socket does not hear itself); an
  // NMT command is, when the worker said it would send one. Anything else is another master:
  // every axis ramps down.
  const bool sync = f.kind() == canopen::FrameKind::kData && !f.extended() && f.id() == canopen::cob::kSync;
  if (sync && kernel_sync_ && bus_.own_sync(frame)) {
    for (AxisController& a : axes_) a.on_sync();  // each drive may answer it
    return;
  }
  bool nmt = f.kind() == canopen::FrameKind::kData && !f.extended() && f.id() == 0x000;
  if (nmt) {
    unsigned expected = own_nmt_.load(std::memory_order_acquire);
    while (expected > 0 && !own_nmt_.compare_exchange_weak(expected, expected - 1, std::memory_order_acq_rel)) {}
    nmt = expected == 0;
    // jouled starts a node (after its boot-up): its PDOs are its own from now on.
    if (!nmt && f.dlc() >= 2 && f[0] == 0x01) {
      for (AxisController& a : axes_) {
        if (f[1] == 0 || f[1] == a.node()) a.on_started();
      }
    }
  }
  if (sync || nmt) {
    if (sync) {
      for (AxisController& a : axes_) a.on_foreign_sync();  // the drives answer it too
    }
    if (other_master_count_++ == 0) {  // one event a cycle, with the count
      other_master_ = Event{};
      other_master_.type = Event::Type::kOtherMaster;
      other_master_.cob_id = static_cast<std::uint16_t>(f.id());
      other_master_.error_register = f.dlc() > 0 ? f[0] : 0;
    }
    for (AxisController& a : axes_) {
      if (a.phase() == Phase::kMoving || a.phase() == Phase::kSettling) a.fault(Reason::kOtherMaster, 0);
    }
    return;
  }
  for (AxisController& a : axes_) {
    if (a.on_frame(f, now_, bus_.syncs())) return;
  }
}

void Cycle::OnEmcy(const canopen::Emergency& emcy) noexcept {
  if (AxisController* a = axis_of(emcy.node)) a->on_emcy(emcy.error_code, emcy.error_register);
}

void Cycle::OnBoot(canopen::NodeId node) noexcept {
  if (AxisController* a = axis_of(node)) a->on_boot();
}

void Cycle::OnHeartbeatLost(canopen::NodeId node) noexcept {
  if (AxisController* a = axis_of(node)) a->on_heartbeat_lost();
}

void Cycle::OnHeartbeatRecovered(canopen::NodeId node) noexcept {
  if (AxisController* a = axis_of(node)) a->on_heartbeat_recovered();
}

void Cycle::execute(const Command& c, TimePoint now) noexcept {
  using T = Command::Type;
  if (c.type == T::kMove) {
    if (c.start_at <= tick_ || c.start_at == TimePoint{}) {
      start_move(c);
    } else if (!refuse_move(c, true)) {  // refused now if it would be refused then; else it waits
      pending_ = c;
      has_pending_ = true;
    }
    return;
  }
  if (c.type == T::kShutdown) shutting_down_ = true;
  if (c.type == T::kStop || c.type == T::kDisable || c.type == T::kShutdown) {
    cancel_pending(c.type == T::kStop      ? Reason::kStopCommand
                   : c.type == T::kDisable ? Reason::kDisabled
                                           : Reason::kShutdown,
                   c.type == T::kShutdown ? ~AxisMask{0} : c.axes);
  }
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    AxisController& a = axes_[i];
    if (c.type != T::kShutdown && (c.axes & (AxisMask{1} << i)) == 0) continue;
    switch (c.type) {
      case T::kStop: a.stop(MoveResult::kStopped, Reason::kStopCommand); break;
      case T::kEnable:
      case T::kFaultReset:
        if (!shutting_down_) a.enable(now);
        break;
      case T::kDisable: a.disable(Reason::kDisabled); break;
      case T::kShutdown: a.disable(Reason::kShutdown); break;
      case T::kConfirmPosition: a.confirm_position(); break;
      case T::kHome: a.start_homing(shutting_down_); break;
      case T::kHomeDone: a.home_done(c.ok); break;
      case T::kVelocity: command_velocity(c, i); break;
      case T::kMove: break;
    }
  }
}

namespace {
// The lowest axis of a mask (0 for none): the one a refusal names.
std::uint8_t first_axis(AxisMask axes) noexcept {
  return static_cast<std::uint8_t>(axes == 0 ? 0 : std::countr_zero(axes));
}
}  // namespace

void Cycle::cancel_pending(Reason reason, AxisMask axes) noexcept {
  if (!has_pending_ || (pending_.axes & axes) == 0) return;
  has_pending_ = false;
  Event refused{};
  refused.type = Event::Type::kMoveRefused;
  refused.move_id = pending_.move_id;
  refused.reason = reason;
  refused.axis = first_axis(pending_.axes & axes);
  emit(refused);
}

bool Cycle::refuse_move(const Command& c, bool to_wait) noexcept {
  Event refused{};
  refused.type = Event::Type::kMoveRefused;
  refused.move_id = c.move_id;
  auto refuse = [&](Reason reason, AxisMask axes) {
    refused.reason = reason;
    refused.axis = first_axis(axes);
    emit(refused);
    return true;
  };
  // One move waits at a time, and its axes are taken.
  if (has_pending_ && (to_wait || (pending_.axes & c.axes) != 0)) return refuse(Reason::kBusy, pending_.axes & c.axes);
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if ((c.axes & (AxisMask{1} << i)) == 0) continue;
    const Activity what = c.replace ? Activity::kReplace : Activity::kMove;
    if (const Reason r = axes_[i].not_ready(what, shutting_down_); r != Reason::kNone)
      return refuse(r, AxisMask{1} << i);
  }
  if ((c.axes >> axes_.size()) != 0 || c.axes == 0) return refuse(Reason::kNone, 0);
  return false;
}

void Cycle::stop_for_other_bus() noexcept {
  cancel_pending(Reason::kOtherBus, ~AxisMask{0});
  for (AxisController& a : axes_) a.stop(MoveResult::kStopped, Reason::kOtherBus);
}

void Cycle::start_move(const Command& c) noexcept {
  if (c.replace) return replace_move(c);
  if (refuse_move(c, false)) return;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if ((c.axes & (AxisMask{1} << i)) != 0) axes_[i].start_move(c.move_id, c.profiles[i]);
  }
}

void Cycle::command_velocity(const Command& c, std::size_t i) noexcept {
  Reason why = has_pending_ && (pending_.axes & (AxisMask{1} << i)) != 0
                   ? Reason::kBusy
                   : axes_[i].not_ready(Activity::kReplace, shutting_down_);
  if (why == Reason::kNone) {
    const auto cycles = static_cast<std::uint64_t>(std::max<std::int64_t>(
        1, std::chrono::duration_cast<std::chrono::nanoseconds>(c.timeout).count() / period_.count()));
    why = axes_[i].command_velocity(c.move_id, c.velocity_rad_s[i], cycles);
  }
  if (why == Reason::kNone) return;
  Event refused{};
  refused.type = Event::Type::kMoveRefused;
  refused.move_id = c.move_id;
  refused.reason = why;
  refused.axis = static_cast<std::uint8_t>(i);
  emit(refused);
}

void Cycle::replace_move(const Command& c) noexcept {
  if (refuse_move(c, false)) return;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if ((c.axes & (AxisMask{1} << i)) == 0) continue;
    // The planner's profile says the kind (optimal, or an s-curve asked for); the cycle plans the
    // same kind from its own state.
    const profiles::Kind kind =
        c.profiles[i].kind() == profiles::Kind::kSCurve ? profiles::Kind::kSCurve : profiles::Kind::kOptimal;
    if (axes_[i].plan_replace(kind, c.target_rad[i], c.duration_s, c.limits[i], replans_[i], replan_starts_[i]) !=
        Reason::kNone) {
      Event refused{};
      refused.type = Event::Type::kMoveRefused;
      refused.move_id = c.move_id;
      refused.reason = Reason::kInfeasible;
      refused.axis = static_cast<std::uint8_t>(i);
      emit(refused);
      return;
    }
  }
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if ((c.axes & (AxisMask{1} << i)) != 0) axes_[i].replace_move(c.move_id, replans_[i], replan_starts_[i]);
  }
}

// One axis of a machine failing stops the others with a ramp (and, through Machine, the other
// buses' axes). What follows from this bus being down or bus-off (its nodes' heartbeats lost)
// was counted when it went: the other buses may move meanwhile.
void Cycle::axis_faulted(std::size_t index, Reason /*reason*/) noexcept {
  if (bus_.state() == BusState::kUp) ++faults_;
  cancel_pending(Reason::kOtherAxis, ~AxisMask{0});
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if (i != index) axes_[i].stop(MoveResult::kStopped, Reason::kOtherAxis);
  }
}

void Cycle::run_axes(TimePoint now) noexcept {
  const AxisTick tick{now, cycle_, bus_.syncs(), shutting_down_};
  const AxisMask sampled = sample_axes_.load(std::memory_order_acquire);
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    canopen::Frame rpdo;
    if (axes_[i].step(tick, rpdo) == drives::CycleResult::kSetpointOutOfRange) ++stats_.setpoint_range_errors;
    bus_.send(rpdo);
    if (trace_enabled_ || (sampled & (AxisMask{1} << i)) != 0) {
      if (!trace_.push(axes_[i].trace(cycle_))) ++stats_.trace_dropped;
    }
  }
}

void Cycle::step(TimePoint now, TimePoint tick) noexcept {
  now_ = now;
  tick_ = tick;
  ++cycle_;
  master_.process(now);
  flush_backlog();
  if (other_master_count_ > 0) {
    other_master_.count = other_master_count_;
    other_master_count_ = 0;
    emit(other_master_);
  }
  Command c;
  while (commands_.pop(c)) execute(c, now);
  if (has_pending_ && pending_.start_at <= tick) {
    has_pending_ = false;
    start_move(pending_);
  }
  run_axes(now);
  if (!kernel_sync_) {
    bus_.send(master_.sync().next());  // after the RPDOs, in the same batch
    bus_.sent_sync();
    for (AxisController& a : axes_) a.on_sync();  // each drive may answer it
  }
  bus_.heartbeat(now);
  bus_.flush();
  update_bus_state();
  if (shutting_down_) check_shutdown();
  publish();
}

// Done when every axis is at rest and out of Operation Enabled; a drive that will not leave it is
// given up on after the timeout, a moving axis never is.
void Cycle::check_shutdown() noexcept {
  if (shutdown_complete_.load(std::memory_order_relaxed)) return;
  ++shutdown_cycles_;
  bool moving = false, enabled = false;
  for (const AxisController& a : axes_) {
    moving = moving || a.phase() != Phase::kHolding;
    enabled = enabled || a.enabled_and_heard();
  }
  const auto limit = static_cast<std::uint64_t>(std::chrono::duration<double>(kShutdownDisableTimeout).count() / dt());
  if (!moving && (!enabled || shutdown_cycles_ > limit)) {
    shutdown_complete_.store(true, std::memory_order_release);
    Event e{};
    e.type = Event::Type::kShutdownComplete;
    emit(e);
  }
}

void Cycle::record_timing(std::chrono::nanoseconds latency, std::chrono::nanoseconds work, bool late,
                          std::uint64_t skipped) noexcept {
  const std::int64_t ns = latency.count();
  stats_.last_latency_ns = ns;
  stats_.worst_latency_ns = std::max(stats_.worst_latency_ns, ns);
  stats_.worst_work_ns = std::max(stats_.worst_work_ns, work.count());
  stats_.latency.add(ns);
  if (latency >= period_) ++stats_.overruns;
  if (late) ++stats_.late_cycles;
  stats_.skipped_periods += skipped;
}

void Cycle::record_steering(std::int64_t phase_ns, std::int64_t worst_phase_ns, std::int64_t interval_us,
                            std::int64_t latency_estimate_ns) noexcept {
  stats_.sync_phase_ns = phase_ns;
  stats_.sync_worst_phase_ns = worst_phase_ns;
  stats_.sync_interval_us = interval_us;
  stats_.sync_latency_estimate_ns = latency_estimate_ns;
}

void Cycle::publish() noexcept {
  Status& s = status_.back();
  s.cycle = cycle_;
  s.axis_count = static_cast<std::uint8_t>(axes_.size());
  s.shutting_down = shutting_down_;
  s.bus = bus_.state();
  s.sync_source = kernel_sync_ ? SyncSource::kKernel : SyncSource::kUserSpace;
  stats_.own_syncs = bus_.own_syncs();
  stats_.send_errors = bus_.send_errors();
  s.bus_stats = master_.bus().stats();
  stats_.cycles = cycle_;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    AxisStatus& o = s.axes[i];
    axes_[i].publish(o);
    o.bus = bus_.state();
    const auto nmt = master_.nmt().state(axes_[i].node());
    o.nmt_heard = nmt.has_value();
    o.nmt_state = nmt ? static_cast<std::uint8_t>(*nmt) : 0;
  }
  s.stats = stats_;
  status_.publish();
}

}  // namespace joule::daemon
