#include "joule/daemon/cycle.hpp"
#include "joule/profiles/stop_ramp.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace joule::daemon {
namespace {

// The reference a drive's reported position is compared with: the target it got this many
// cycles ago (RPDO before SYNC k, interpolated until SYNC k+1, reported in the TPDO of SYNC k+1,
// read by the master in cycle k+2).
// CSP adds a period: the drive's cubic interpolation runs a period behind its newest target.
constexpr std::size_t kCsvFeedbackDelayCycles = 2;
constexpr std::size_t kCspFeedbackDelayCycles = 3;
// Consecutive samples at rest in the position tolerance that complete a move.
constexpr unsigned kRestCycles = 3;
// Consecutive cycles above the current limit before the axis is stopped: one sample is noise.
constexpr unsigned kCurrentOverCycles = 5;
// Without feedback_timeout_ms, this many SYNC periods without a trusted sample lose the feedback.
constexpr unsigned kFeedbackTimeoutPeriods = 10;
// Trusted samples at rest that end a quick stop (Disable Operation after it).
constexpr unsigned kQuickStopRestSamples = 3;
// How long shutdown waits for the drives to leave Operation Enabled.
constexpr std::chrono::milliseconds kShutdownDisableTimeout{1000};

// The reference the latest feedback sample belongs to: the pipeline delay, plus the cycles since
// that sample came (a TPDO that missed its cycle is older than it looks).
template <typename A>
std::size_t feedback_delay(const A& a) noexcept {
  const std::size_t base = a.setup.mode == drives::StreamMode::kCsp ? kCspFeedbackDelayCycles : kCsvFeedbackDelayCycles;
  return std::min<std::size_t>(base + a.cycles_since_sample, std::tuple_size_v<decltype(a.ref_history)> - 1);
}

bool enabled_state(drives::State s) noexcept { return s == drives::State::kOperationEnabled; }
bool fault_state(drives::State s) noexcept {
  return s == drives::State::kFault || s == drives::State::kFaultReactionActive;
}

}  // namespace

std::string_view to_string(MoveResult result) noexcept {
  switch (result) {
    case MoveResult::kCompleted: return "completed";
    case MoveResult::kStopped: return "stopped";
    case MoveResult::kFault: return "fault";
  }
  return "?";
}

std::string_view to_string(Reason reason) noexcept {
  switch (reason) {
    case Reason::kNone: return "";
    case Reason::kStopCommand: return "stop command";
    case Reason::kShutdown: return "daemon shutting down";
    case Reason::kDisabled: return "drive disabled";
    case Reason::kDriveFault: return "drive fault";
    case Reason::kHeartbeatLost: return "heartbeat lost";
    case Reason::kFollowingError: return "following error above the limit";
    case Reason::kPositionLimit: return "position outside the limits";
    case Reason::kCurrentLimit: return "current above the limit";
    case Reason::kFeedback: return "implausible feedback from the drive";
    case Reason::kBusDown: return "the CAN bus is down";
    case Reason::kOtherMaster: return "another master on the bus";
    case Reason::kOtherAxis: return "another axis faulted";
    case Reason::kOtherBus: return "an axis on another bus faulted";
    case Reason::kNotEnabled: return "axis not in Operation Enabled";
    case Reason::kBusy: return "axis is moving";
    case Reason::kLost: return "axis heartbeat lost";
    case Reason::kSetpointRange: return "setpoint outside the drive's range";
    case Reason::kNotHomed: return "axis not homed";
    case Reason::kHomingError: return "the drive reported a homing error";
    case Reason::kHomingTimeout: return "homing took longer than homing.timeout_ms";
    case Reason::kFeedbackLost: return "feedback lost";
    case Reason::kTwoSources: return "two nodes answer on the drive's COB-ID";
    case Reason::kPositionJump: return "the position of an enabled drive jumped";
  }
  return "?";
}

bool needs_quick_stop(Reason reason) noexcept {
  switch (reason) {
    case Reason::kFeedback:
    case Reason::kFeedbackLost:
    case Reason::kTwoSources:
    case Reason::kPositionJump:
    case Reason::kFollowingError:
    case Reason::kPositionLimit: return true;
    default: return false;
  }
}

std::string_view to_string(Phase phase) noexcept {
  switch (phase) {
    case Phase::kHolding: return "holding";
    case Phase::kMoving: return "moving";
    case Phase::kSettling: return "settling";
    case Phase::kStopping: return "stopping";
    case Phase::kHoming: return "homing";
  }
  return "?";
}

Cycle::Cycle(canopen::Bus& bus, const CycleSetup& setup, bool trace)
    : period_(setup.period),
      master_(bus, this, setup.sync_counter),
      trace_enabled_(trace),
      master_node_(setup.master_node),
      master_heartbeat_(setup.master_heartbeat),
      kernel_sync_(setup.kernel_sync),
      sync_counter_(setup.sync_counter) {
  if (setup.axes.empty()) throw std::invalid_argument("the cycle needs at least one axis");
  if (setup.axes.size() > kMaxAxes) {
    throw std::invalid_argument("at most " + std::to_string(kMaxAxes) + " axes, got " +
                                std::to_string(setup.axes.size()));
  }
  if (period_ <= std::chrono::nanoseconds::zero()) throw std::invalid_argument("the cycle period must be positive");
  axes_.reserve(setup.axes.size());
  for (const AxisSetup& s : setup.axes) {
    if (const std::string bad = s.units.validate(); !bad.empty()) {
      throw std::invalid_argument("node " + std::to_string(s.node) + ": " + bad);
    }
    master_.add_node(s.node, {}, s.heartbeat_timeout);
    axes_.push_back(Axis{s, drives::CyclicDrive(s.node, s.mode, s.units, s.current_feedback, 1, s.enabler)});
    EnergyMeterSetup e;
    e.resistance_ohm = s.motor.resistance_ohm;
    e.torque_constant_nm_a = s.motor.torque_constant_nm_a;
    e.radians_per_increment = 2.0 * std::numbers::pi / s.units.increments_per_revolution;
    // One count of 0x6078 is a per mille of the rated current; of 0x6077 a per mille of the
    // rated torque, over K.
    e.current_resolution_a = s.current_feedback == drives::CurrentFeedback::kCurrent ? s.units.rated_current_a / 1000.0
                             : s.motor.torque_constant_nm_a > 0.0
                                 ? s.units.rated_torque_nm / 1000.0 / s.motor.torque_constant_nm_a
                                 : 0.0;
    e.current_delay_s = s.current_delay_s;
    e.period_s = dt();
    axes_.back().meter = EnergyMeter(e);
    axes_.back().homed = !s.needs_homing;
    axes_.back().drive.stream_current_mean(s.current_mean);
    // A sample further than the axis can move in a period is not believed: 1.5 times the
    // velocity limit, or 20 000 rpm at the motor without one, plus two increments.
    const double v_motor = s.motion.has_velocity() ? 1.5 * s.motion.velocity * s.units.gear_ratio + 0.5 : 2094.0;
    const double inc_per_motor_rad = s.units.increments_per_revolution / (2.0 * std::numbers::pi);
    drives::CyclicDrive& d = axes_.back().drive;
    d.set_max_step(v_motor * dt() * inc_per_motor_rad + 2.0);
    d.set_max_velocity(v_motor * inc_per_motor_rad * s.units.velocity_factor + 2.0);
    const auto timeout = s.feedback_timeout.count() > 0
                             ? std::chrono::duration<double>(s.feedback_timeout).count() / dt()
                             : static_cast<double>(kFeedbackTimeoutPeriods);
    d.set_feedback_timeout(static_cast<unsigned>(std::clamp(std::ceil(timeout), 1.0, 1e6)));
    // Turning when enabled: faster than 2 % of the velocity limit (or 0.1 rad/s) in two agreeing
    // samples; the cycle then brings it to rest from its motion.
    const double v_turning = std::max(0.1, s.motion.has_velocity() ? 0.02 * s.motion.velocity : 0.1);
    d.set_turning_step(v_turning * s.units.gear_ratio * dt() * inc_per_motor_rad + 2.0, dt());
    d.set_quick_stop_supported(s.quick_stop);
  }
  status_.back().axis_count = static_cast<std::uint8_t>(axes_.size());
}

double Cycle::dt() const noexcept { return std::chrono::duration<double>(period_).count(); }

std::string_view to_string(BusState state) noexcept {
  switch (state) {
    case BusState::kUp: return "up";
    case BusState::kDown: return "down";
    case BusState::kBusOff: return "bus-off";
  }
  return "?";
}

void Cycle::send(const canopen::Frame& frame) noexcept {
  if (tx_count_ == tx_.size()) flush();
  tx_[tx_count_++] = frame;
}

// The cycle's frames go out together, in order (one sendmmsg on SocketCAN).
void Cycle::flush() noexcept {
  if (tx_count_ == 0) return;
  std::error_code ec;
  const std::size_t sent = master_.bus().send_batch(std::span<const canopen::Frame>(tx_.data(), tx_count_), ec);
  if (sent > 0) sent_ok_ = true;
  stats_.send_errors += tx_count_ - sent;
  tx_count_ = 0;
  if (ec == std::errc::network_down || ec == std::errc::no_such_device || ec == std::errc::network_unreachable) {
    send_failed_down_ = true;
  }
}

// Once per cycle, after its sends: the interface down (sends fail with ENETDOWN), or the
// controller bus-off (an error frame said so, and nothing has been received since), ends every
// move with a named reason; the return is reported too.
void Cycle::update_bus_state() noexcept {
  const canopen::BusStats& s = master_.bus().stats();
  BusState next = bus_state_;
  if (send_failed_down_ && !sent_ok_) {
    next = BusState::kDown;
  } else if (s.bus_off != bus_off_seen_) {
    bus_off_seen_ = s.bus_off;
    next = BusState::kBusOff;
  } else if (sent_ok_ && (bus_state_ == BusState::kDown || s.rx_frames != rx_seen_)) {
    next = BusState::kUp;  // frames go out again (down), or come in again (bus-off recovered)
  }
  rx_seen_ = s.rx_frames;
  send_failed_down_ = sent_ok_ = false;
  if (next == bus_state_) return;
  bus_state_ = next;
  Event e{};
  e.type = Event::Type::kBusChanged;
  e.bus_state = next;
  emit(e);
  if (next != BusState::kUp) {
    ++faults_;
    cancel_pending(Reason::kBusDown, ~AxisMask{0});
    for (std::size_t i = 0; i < axes_.size(); ++i) {
      if (axes_[i].phase != Phase::kHolding) finish_move(i, MoveResult::kFault, Reason::kBusDown);
    }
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

Cycle::Axis* Cycle::axis_of(canopen::NodeId node) noexcept {
  for (Axis& a : axes_) {
    if (a.setup.node == node) return &a;
  }
  return nullptr;
}

void Cycle::assume_booted(TimePoint now) noexcept {
  for (const Axis& a : axes_) master_.nmt().assume_heard(a.setup.node, now);
}

void Cycle::OnFrame(const canopen::ReceivedFrame& frame) noexcept {
  const canopen::Frame& f = frame.frame;
  // A SYNC here is jouled's only when the kernel produces it (a socket does not hear itself); an
  // NMT command is, when the worker said it would send one. Anything else is another master:
  // every axis ramps down.
  const bool sync = f.kind() == canopen::FrameKind::kData && !f.extended() && f.id() == canopen::cob::kSync;
  if (sync && kernel_sync_ && own_sync(frame)) return;
  bool nmt = f.kind() == canopen::FrameKind::kData && !f.extended() && f.id() == 0x000;
  if (nmt) {
    unsigned expected = own_nmt_.load(std::memory_order_acquire);
    while (expected > 0 && !own_nmt_.compare_exchange_weak(expected, expected - 1, std::memory_order_acq_rel)) {}
    nmt = expected == 0;
    // jouled starts a node (after its boot-up): its PDOs are its own from now on.
    if (!nmt && f.dlc() >= 2 && f[0] == 0x01) {
      for (Axis& a : axes_) {
        if (f[1] == 0 || f[1] == a.setup.node) a.drive.started();
      }
    }
  }
  if (sync || nmt) {
    if (sync) {
      for (Axis& a : axes_) a.drive.on_foreign_sync();  // the drives answer it too
    }
    if (other_master_count_++ == 0) {  // one event a cycle, with the count
      other_master_ = Event{};
      other_master_.type = Event::Type::kOtherMaster;
      other_master_.cob_id = static_cast<std::uint16_t>(f.id());
      other_master_.error_register = f.dlc() > 0 ? f[0] : 0;
    }
    for (std::size_t i = 0; i < axes_.size(); ++i) {
      if (axes_[i].phase == Phase::kMoving || axes_[i].phase == Phase::kSettling)
        fault_axis(i, Reason::kOtherMaster, 0);
    }
    return;
  }
  for (Axis& a : axes_) {
    if (!a.drive.on_frame(f, now_)) continue;
    // Each complete sample is integrated as it comes: a cycle that ran late finds two.
    const drives::Feedback& fb = a.drive.feedback();
    if (fb.tpdos != a.last_tpdos && (!a.setup.current_mean || fb.mean_tpdos == fb.tpdos)) integrate_energy(a);
    return;
  }
}

// jouled's kernel SYNC comes back from this host (on a real bus, a SYNC from the wire is never
// jouled's), with jouled's length and counter sequence, and no faster than the kernel timer can
// send it: the steering keeps its interval above 3/4 of the period, so 16 of them span at least
// 11 periods; another producer at any rate near ours packs 16 into fewer than 9.
bool Cycle::own_sync(const canopen::ReceivedFrame& frame) noexcept {
  const canopen::Frame& f = frame.frame;
  if (!frame.local) return false;
  const bool counter = sync_counter_ >= 2 && sync_counter_ <= 240;
  if (f.dlc() != (counter ? 1U : 0U)) return false;
  if (counter && own_syncs_ > 0) {
    const std::uint8_t next = last_counter_ >= sync_counter_ ? 1 : static_cast<std::uint8_t>(last_counter_ + 1);
    if (f[0] != next) return false;
  }
  const std::size_t slot = own_syncs_ % recent_syncs_.size();
  if (own_syncs_ >= recent_syncs_.size() && frame.timestamp != canopen::Timestamp{}) {
    const auto span = frame.timestamp - recent_syncs_[slot];  // over the last 16 intervals
    if (span < 9 * period_) return false;
  }
  recent_syncs_[slot] = frame.timestamp;
  if (counter) last_counter_ = f[0];
  ++own_syncs_;
  ++syncs_;
  for (Axis& a : axes_) a.drive.on_sync();  // each drive may answer it
  last_own_sync_ = frame.timestamp;
  return true;
}

void Cycle::OnEmcy(const canopen::Emergency& emcy) noexcept {
  Axis* a = axis_of(emcy.node);
  if (a == nullptr) return;
  if (emcy.error_code != 0) {
    a->last_error_code = emcy.error_code;
    a->drive.enabler().set_error_code(emcy.error_code);
  }
  // Coalesced per node and code: a flood is one event a cycle for each of its codes, with the count.
  for (std::size_t i = 0; i < a->emcy_codes; ++i) {
    Axis::EmcyTally& t = a->emcy[i];
    if (t.code == emcy.error_code && t.error_register == emcy.error_register) {
      if (t.count < UINT32_MAX) ++t.count;
      return;
    }
  }
  if (a->emcy_codes == a->emcy.size()) flush_emcy(*a);  // more codes than it tallies: out with these
  a->emcy[a->emcy_codes++] = Axis::EmcyTally{emcy.error_code, emcy.error_register, 1};
}

void Cycle::flush_emcy(Axis& a) noexcept {
  for (std::size_t i = 0; i < a.emcy_codes; ++i) {
    Event e{};
    e.type = Event::Type::kEmcy;
    e.axis = static_cast<std::uint8_t>(&a - axes_.data());
    e.error_code = a.emcy[i].code;
    e.error_register = a.emcy[i].error_register;
    e.count = a.emcy[i].count;
    emit(e);
  }
  a.emcy_codes = 0;
}

void Cycle::OnBoot(canopen::NodeId node) noexcept {
  Axis* a = axis_of(node);
  if (a == nullptr) return;
  a->needs_setup = true;
  a->drive.reset();  // nothing from before the boot: statusword, position, enabler
  a->boot_report = true;
  if (!a->setup.absolute_encoder) a->position_unverified = true;  // it counts from a new origin
  if (a->setup.needs_homing) a->homed = false;
  a->meter.restart();  // its position counts from a new origin
  Event e{};
  e.type = Event::Type::kBooted;
  e.axis = static_cast<std::uint8_t>(a - axes_.data());
  emit(e);
}

void Cycle::OnHeartbeatLost(canopen::NodeId node) noexcept {
  Axis* a = axis_of(node);
  if (a == nullptr || a->lost) return;
  a->lost = true;
  const auto index = static_cast<std::size_t>(a - axes_.data());
  Event e{};
  e.type = Event::Type::kHeartbeatLost;
  e.axis = static_cast<std::uint8_t>(index);
  emit(e);
  fault_axis(index, Reason::kHeartbeatLost, 0);
}

void Cycle::OnHeartbeatRecovered(canopen::NodeId node) noexcept {
  Axis* a = axis_of(node);
  if (a == nullptr || !a->lost) return;
  a->lost = false;
  Event e{};
  e.type = Event::Type::kHeartbeatRecovered;
  e.axis = static_cast<std::uint8_t>(a - axes_.data());
  emit(e);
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
    Axis& a = axes_[i];
    if (c.type != T::kShutdown && (c.axes & (AxisMask{1} << i)) == 0) continue;
    switch (c.type) {
      case T::kStop:
        if (a.phase == Phase::kMoving || a.phase == Phase::kSettling || a.phase == Phase::kHoming)
          stop(a, MoveResult::kStopped, Reason::kStopCommand);
        break;
      case T::kEnable:
      case T::kFaultReset: {
        if (shutting_down_) break;
        a.needs_setup = false;
        a.faulted = false;
        // Still braking from a quick stop (enabling now would cut it short), or two nodes still answer.
        const bool braking = a.drive.reaction() == drives::Reaction::kQuickStop;
        const bool two = a.two_sources && !a.drive.single_source();
        if (braking || two) {
          Event e{};
          e.type = Event::Type::kEnableFailed;
          e.axis = static_cast<std::uint8_t>(i);
          e.failure.state = a.drive.feedback().state;
          e.failure.quick_stop = braking;
          e.failure.two_sources = two;
          emit(e);
          break;
        }
        a.two_sources = false;
        a.drive.enable(now);
        break;
      }
      case T::kDisable:
      case T::kShutdown:
        if (a.phase == Phase::kMoving || a.phase == Phase::kSettling || a.phase == Phase::kHoming) {
          stop(a, MoveResult::kStopped, c.type == T::kShutdown ? Reason::kShutdown : Reason::kDisabled);
        }
        a.disable_after_stop = true;
        break;
      case T::kConfirmPosition: a.position_unverified = false; break;
      case T::kHome: start_homing(i); break;
      case T::kHomeDone:
        if (a.phase == Phase::kHoming && a.homing_step == Axis::HomingStep::kDone) {
          a.phase = Phase::kHolding;
          a.drive.set_homing(false, false);  // the hold is captured from the next sample
          a.was_controllable = false;        // and the reference restarts there
          if (!c.ok) a.homed = false;
        }
        break;
      case T::kMove: break;
    }
  }
}

Reason Cycle::not_ready(const Axis& a) const noexcept {
  if (a.lost || a.needs_setup) return Reason::kLost;
  if (a.phase != Phase::kHolding) return Reason::kBusy;
  if (a.two_sources) return Reason::kTwoSources;
  if (!a.drive.trusted()) return Reason::kFeedbackLost;
  if (shutting_down_) return Reason::kShutdown;
  if (!enabled_state(a.drive.feedback().state) || a.drive.enabler().status() != drives::EnableStatus::kEnabled)
    return Reason::kNotEnabled;
  return Reason::kNone;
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
    Reason r = not_ready(axes_[i]);
    if (r == Reason::kNone && !axes_[i].homed) r = Reason::kNotHomed;
    if (r != Reason::kNone) return refuse(r, AxisMask{1} << i);
  }
  if ((c.axes >> axes_.size()) != 0 || c.axes == 0) return refuse(Reason::kNone, 0);
  return false;
}

void Cycle::stop_for_other_bus() noexcept {
  cancel_pending(Reason::kOtherBus, ~AxisMask{0});
  for (Axis& a : axes_) stop(a, MoveResult::kStopped, Reason::kOtherBus);
}

void Cycle::start_move(const Command& c) noexcept {
  if (refuse_move(c, false)) return;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if ((c.axes & (AxisMask{1} << i)) == 0) continue;
    Axis& a = axes_[i];
    a.phase = Phase::kMoving;
    a.move_id = c.move_id;
    a.profile = c.profiles[i];
    a.start_rad = a.ref_position;
    a.move_cycle = 0;
    a.settle_cycles = 0;
    a.rest_cycles = 0;
    a.m = MoveMeasurement{};
    a.m.energy_measured = a.setup.current_feedback != drives::CurrentFeedback::kNone;
    a.m.start_position_rad = a.drive.feedback().position_rad;
    a.m.mechanical_uncertainty_j = a.m.electrical_uncertainty_j = a.m.electrical_noregen_uncertainty_j =
        a.meter.boundary_uncertainty_j();
  }
}

void Cycle::stop(Axis& a, MoveResult result, Reason reason) noexcept {
  if (a.phase == Phase::kHoming) {  // the drive stops its own homing when bit 4 falls
    if (a.homing_step == Axis::HomingStep::kEdge || a.homing_step == Axis::HomingStep::kRunning) {
      a.pending_result = result;
      a.pending_reason = reason;
      a.homing_step = Axis::HomingStep::kEnding;
      a.homing_ending_cycles = 0;
    }
    return;
  }
  if (a.phase == Phase::kHolding || a.phase == Phase::kStopping) return;
  a.pending_result = result;
  a.pending_reason = reason;
  // Decelerate within the limits; an axis without an acceleration limit stops as hard as its own
  // move accelerated.
  a.stop_acceleration = a.setup.motion.has_acceleration()
                            ? a.setup.motion.acceleration
                            : std::max(a.profile.peak_acceleration(), std::abs(a.ref_acceleration));
  if (!(a.stop_acceleration > 0.0)) a.stop_acceleration = 1.0;
  a.phase = Phase::kStopping;
}

// Enabled while it turned: the reference starts with the motor's velocity (the drive layer kept
// the target moving with it) and ramps to rest within the limits; no move, no record.
void Cycle::catch_motion(Axis& a) noexcept {
  a.ref_velocity = a.drive.coast_step() / a.setup.units.increments_per_rad() / dt();
  a.ref_acceleration = 0.0;
  a.phase = Phase::kStopping;
  a.catching = true;
  a.move_id = 0;
  a.move_cycle = 0;
  a.m = MoveMeasurement{};
  a.pending_result = MoveResult::kStopped;
  a.pending_reason = Reason::kNone;
  a.stop_acceleration = a.setup.motion.has_acceleration()            ? a.setup.motion.acceleration
                        : a.setup.quick_stop_deceleration_rad_s2 > 0 ? a.setup.quick_stop_deceleration_rad_s2
                                                                     : 10.0 * std::abs(a.ref_velocity) + 1.0;
}

void Cycle::finish_move(std::size_t index, MoveResult result, Reason reason) noexcept {
  Axis& a = axes_[index];
  if (a.phase == Phase::kHolding) return;
  if (a.catching) {
    a.catching = false;
    a.phase = Phase::kHolding;
    a.ref_velocity = a.ref_acceleration = 0.0;
    return;
  }
  if (a.phase == Phase::kHoming) {
    if (a.homing_step != Axis::HomingStep::kDone) end_homing(index, result, reason);
    return;
  }
  a.m.final_position_rad = a.drive.feedback().position_rad;
  const double boundary = a.meter.boundary_uncertainty_j();
  a.m.mechanical_uncertainty_j += boundary;
  a.m.electrical_uncertainty_j += boundary;
  a.m.electrical_noregen_uncertainty_j += boundary;
  a.m.elapsed_s = static_cast<double>(a.move_cycle) * dt();
  Event e{};
  e.type = Event::Type::kMoveFinished;
  e.axis = static_cast<std::uint8_t>(index);
  e.move_id = a.move_id;
  e.result = result;
  e.reason = reason;
  e.error_code = reason == Reason::kDriveFault ? a.last_error_code : 0;
  e.measurement = a.m;
  emit(e);
  a.phase = Phase::kHolding;
  a.ref_velocity = 0.0;
  a.ref_acceleration = 0.0;
  a.move_id = 0;
}

void Cycle::fault_axis(std::size_t index, Reason reason, std::uint16_t code) noexcept {
  Axis& a = axes_[index];
  const bool uncontrollable = reason == Reason::kDriveFault || reason == Reason::kHeartbeatLost;
  const drives::State state = a.drive.feedback().state;
  const bool powered = state == drives::State::kOperationEnabled || state == drives::State::kQuickStopActive;
  if (uncontrollable) {
    finish_move(index, MoveResult::kFault, reason);
    a.ref_position = a.setup.units.position_from_drive(a.drive.hold_increments());
  } else if (needs_quick_stop(reason) && (powered || a.drive.reaction() != drives::Reaction::kNone)) {
    // The drive brakes on its own encoder: the move ends here, its record with what it cost so far.
    if (a.drive.reaction() == drives::Reaction::kNone) {
      a.drive.quick_stop();
      a.rest_samples = 0;
      a.quick_stop_cycles = 0;
      Event e{};
      e.type = Event::Type::kQuickStop;
      e.axis = static_cast<std::uint8_t>(index);
      e.reason = reason;
      emit(e);
    }
    // A fault that already stops it stays the move's reason: this one follows from it.
    const bool first = !(a.phase == Phase::kStopping && a.pending_result == MoveResult::kFault);
    finish_move(index, MoveResult::kFault, first ? reason : a.pending_reason);
    a.ref_velocity = a.ref_acceleration = 0.0;
  } else if (a.phase == Phase::kStopping) {
    a.pending_result = MoveResult::kFault;
    a.pending_reason = reason;
  } else {
    stop(a, MoveResult::kFault, reason);
  }
  if (reason == Reason::kDriveFault) {
    Event e{};
    e.type = Event::Type::kDriveFault;
    e.axis = static_cast<std::uint8_t>(index);
    e.error_code = code;
    emit(e);
  }
  // One axis of a machine failing stops the others with a ramp (and, through Machine, the other
  // buses' axes). What follows from this bus being down or bus-off (its nodes' heartbeats lost)
  // was counted when it went: the other buses may move meanwhile.
  if (bus_state_ == BusState::kUp) ++faults_;
  cancel_pending(Reason::kOtherAxis, ~AxisMask{0});
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if (i != index) stop(axes_[i], MoveResult::kStopped, Reason::kOtherAxis);
  }
}

void Cycle::integrate_energy(Axis& a) noexcept {
  const drives::Feedback& f = a.drive.feedback();
  if (f.tpdos == a.last_tpdos) return;
  a.last_tpdos = f.tpdos;
  // The SYNC this sample answers. A drive answers its SYNCs in order, one TPDO each: one it still
  // owes beyond what it owes for good is answered late (a burst after a starved moment, an
  // adapter's batching), and each late answer is one period. What it owes for good (the fewest
  // it owed over the last samples) is an answer that never came: a gap the next sample covers,
  // its bound growing with the gap.
  const unsigned owed = a.drive.unanswered_syncs();
  a.owed_low = std::min(a.owed_low, owed);
  if (++a.owed_samples >= kOwedWindow) {
    a.owed_floor = a.owed_low;
    a.owed_low = UINT_MAX;
    a.owed_samples = 0;
  }
  const std::uint64_t late = std::min<std::uint64_t>(owed - std::min(owed, a.owed_floor), syncs_);
  const std::uint64_t answered = syncs_ - late;
  const auto periods = static_cast<unsigned>(
      answered > a.sample_sync ? std::clamp<std::uint64_t>(answered - a.sample_sync, 1, 1000) : 1);
  a.sample_sync = std::max(answered, a.sample_sync + 1);
  const profiles::Motor& m = a.setup.motor;
  if (a.setup.current_feedback == drives::CurrentFeedback::kNone) {  // nothing to measure with
    if (a.phase != Phase::kHolding) a.m.energy_measured = false;
    return;
  }
  double i = f.current_a;
  if (!std::isfinite(i)) i = m.torque_constant_nm_a > 0 ? f.torque_nm / m.torque_constant_nm_a : 0.0;
  const double mean =
      a.setup.current_mean && f.mean_tpdos == f.tpdos ? f.current_mean_a : std::numeric_limits<double>::quiet_NaN();
  // Without the mean, the current inside the interval may leave the line between its samples by
  // the inertial current of the setpoints' acceleration change around it.
  const auto [lo, hi] = std::minmax_element(a.acc_history.begin(), a.acc_history.end());
  const double hidden =
      m.torque_constant_nm_a > 0.0 ? m.inertia_kg_m2 * m.gear_ratio * (*hi - *lo) / m.torque_constant_nm_a : 0.0;
  const EnergySums e = a.meter.sample(f.position_increments, i, mean, periods, hidden);
  a.total.add(e);
  a.mechanical_returned_j += std::max(0.0, -e.mechanical_j);
  a.electrical_returned_j += std::max(0.0, -e.electrical_j);
  if (a.phase == Phase::kHolding) return;
  a.m.add(e);
  a.m.peak_current_a = std::max(a.m.peak_current_a, std::abs(i));
}

void Cycle::advance_reference(Axis& a) noexcept {
  const double h = dt();
  switch (a.phase) {
    case Phase::kHolding:
    case Phase::kHoming:  // the drive moves itself (run_homing)
      a.ref_velocity = 0.0;
      a.ref_acceleration = 0.0;
      break;
    case Phase::kMoving: {
      const double t = static_cast<double>(a.move_cycle) * h;
      const profiles::State s = a.profile.at(t);
      a.ref_position = a.start_rad + s.position;
      a.ref_velocity = s.velocity;
      a.ref_acceleration = s.acceleration;
      if (t >= a.profile.duration()) a.phase = Phase::kSettling;
      break;
    }
    case Phase::kSettling:
      a.ref_position = a.start_rad + a.profile.theta();
      a.ref_velocity = 0.0;
      a.ref_acceleration = 0.0;
      break;
    case Phase::kStopping: {
      // Brake to rest (profiles/stop_ramp.hpp), jerk-limited, from the reference state.
      const profiles::RampState next = profiles::stop_ramp_step({a.ref_position, a.ref_velocity, a.ref_acceleration},
                                                                a.stop_acceleration, a.setup.motion.jerk, h);
      a.ref_position = next.position;
      a.ref_velocity = next.velocity;
      a.ref_acceleration = next.acceleration;
      if (next.at_rest()) {
        const auto index = static_cast<std::size_t>(&a - axes_.data());
        ++a.move_cycle;
        finish_move(index, a.pending_result, a.pending_reason);
        return;
      }
      break;
    }
  }
  if (a.phase != Phase::kHolding) ++a.move_cycle;
}

void Cycle::start_homing(std::size_t index) noexcept {
  Axis& a = axes_[index];
  Reason r = not_ready(a);
  if (r == Reason::kNone && !a.drive.hold_captured()) r = Reason::kNotEnabled;
  if (r != Reason::kNone) {
    Event e{};
    e.type = Event::Type::kHomingRefused;
    e.axis = static_cast<std::uint8_t>(index);
    e.reason = r;
    emit(e);
    return;
  }
  a.phase = Phase::kHoming;
  a.homing_step = Axis::HomingStep::kEdge;
  a.homing_progress = false;
  a.homing_ending_cycles = 0;
  a.homed = false;  // the drive is about to set a new origin
  a.move_cycle = 0;
  a.move_id = 0;
  a.pending_result = MoveResult::kCompleted;
  a.pending_reason = Reason::kNone;
  a.m = MoveMeasurement{};
  a.m.energy_measured = a.setup.current_feedback != drives::CurrentFeedback::kNone;
  a.m.start_position_rad = a.drive.feedback().position_rad;
}

// The drive homes itself (mode 6); the cycle gives it the edge of bit 4, watches the statusword
// and gives up after the timeout. A drive's statusword before it has seen the edge can still show
// the end of an earlier homing: an end counts once the drive has shown it is homing, or from the
// third sample after the edge (the first sample taken after it is the second).
void Cycle::run_homing(std::size_t index) noexcept {
  Axis& a = axes_[index];
  const drives::Feedback& f = a.drive.feedback();
  a.ref_position = f.position_rad;  // no reference of jouled's: the drive moves itself
  a.ref_velocity = a.ref_acceleration = 0.0;
  a.ref_history.fill(a.ref_position);
  ++a.move_cycle;
  const drives::HomingStatus status = drives::decode_homing(f.statusword);
  using Step = Axis::HomingStep;
  const Step entry = a.homing_step;
  switch (a.homing_step) {
    case Step::kEdge:  // one cycle with bit 4 low, for the edge
      a.homing_step = Step::kRunning;
      a.homing_edge_tpdos = f.tpdos + 1;
      break;
    case Step::kRunning: {
      const bool after_edge = f.tpdos >= a.homing_edge_tpdos + 3;
      if (f.tpdos > a.homing_edge_tpdos &&
          (status == drives::HomingStatus::kInProgress || status == drives::HomingStatus::kAttainedMoving))
        a.homing_progress = true;
      const bool believed = a.homing_progress || after_edge;
      const auto timeout =
          static_cast<std::uint64_t>(std::chrono::duration<double>(a.setup.homing_timeout).count() / dt());
      if (believed && status == drives::HomingStatus::kCompleted) {
        end_homing(index, MoveResult::kCompleted, Reason::kNone);
      } else if (believed && (status == drives::HomingStatus::kError || status == drives::HomingStatus::kErrorMoving)) {
        stop(a, MoveResult::kFault, Reason::kHomingError);  // and wait until it rests
      } else if (a.move_cycle > timeout) {
        stop(a, MoveResult::kFault, Reason::kHomingTimeout);
      }
      break;
    }
    case Step::kEnding: {  // bit 4 low: the drive stops its homing
      ++a.homing_ending_cycles;
      const bool at_rest = (f.statusword & drives::statusword::kTargetReached) != 0 && a.homing_ending_cycles >= 3;
      const auto limit = static_cast<std::uint64_t>(2.0 / dt()) + 3;
      if (at_rest || a.homing_ending_cycles > limit) end_homing(index, a.pending_result, a.pending_reason);
      break;
    }
    case Step::kDone:
      if (shutting_down_) {  // the worker may not switch the mode back: jouled disables it as it is
        a.phase = Phase::kHolding;
        a.drive.set_homing(false, false);
        a.was_controllable = false;
        return;
      }
      break;
  }
  // Bit 4 is high from the cycle after the edge until the homing has ended.
  a.drive.set_homing(true, entry == Step::kRunning && a.homing_step != Step::kDone);
}

void Cycle::end_homing(std::size_t index, MoveResult result, Reason reason) noexcept {
  Axis& a = axes_[index];
  a.homing_step = Axis::HomingStep::kDone;
  a.drive.set_homing(true, false);
  const drives::Feedback& f = a.drive.feedback();
  if (result == MoveResult::kCompleted) {
    a.homed = true;
    a.position_unverified = false;  // the homing gave it a reference
  }
  a.m.final_position_rad = f.position_rad;
  a.m.elapsed_s = static_cast<double>(a.move_cycle) * dt();
  Event e{};
  e.type = Event::Type::kHomingFinished;
  e.axis = static_cast<std::uint8_t>(index);
  e.result = result;
  e.reason = reason;
  e.statusword = f.statusword;
  e.measurement = a.m;
  emit(e);
}

// What the drive layer made of this cycle's samples. Rejected frames and single-frame states
// are reported and counted in the move's record (its energy is then flagged); nothing of them
// steers the axis. A jump of a powered drive, two sources on its COB-ID and lost feedback are
// faults: the drive quick-stops on its own encoder, since jouled's feedback cannot steer a ramp.
// A new origin (power stage off, or a homing) restarts the energy account and, unless a homing
// set it, leaves the position to be confirmed.
void Cycle::check_feedback(std::size_t index) noexcept {
  Axis& a = axes_[index];
  const drives::Feedback& f = a.drive.feedback();
  const auto axis = static_cast<std::uint8_t>(index);
  if (f.rejected != a.rejected_seen) {
    const auto fresh = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.rejected - a.rejected_seen, UINT32_MAX));
    a.rejected_seen = f.rejected;
    if (a.phase != Phase::kHolding) a.m.feedback_faults += fresh;
    Event e{};
    e.type = Event::Type::kFeedbackRejected;
    e.axis = axis;
    e.feedback_fault = f.last_fault;
    e.count = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.rejected, UINT32_MAX));
    emit(e);
  }
  if (f.garbage_states != a.garbage_seen) {
    a.garbage_seen = f.garbage_states;
    Event e{};
    e.type = Event::Type::kGarbageState;
    e.axis = axis;
    e.state = a.drive.trust().garbage_state();
    e.count = static_cast<std::uint32_t>(std::min<std::uint64_t>(f.garbage_states, UINT32_MAX));
    emit(e);
  }
  if (f.second_source != a.second_source_seen) {
    a.second_source_seen = f.second_source;
    if (!a.two_sources) {
      a.two_sources = true;  // until a fault reset: neither source is followed
      Event e{};
      e.type = Event::Type::kTwoSources;
      e.axis = axis;
      e.cob_id = static_cast<std::uint16_t>(canopen::cob::tpdo(1, a.setup.node));
      emit(e);
      fault_axis(index, Reason::kTwoSources, 0);
    }
  }
  if (f.enabled_jumps != a.enabled_jumps_seen) {
    const bool first = a.drive.reaction() == drives::Reaction::kNone;
    a.enabled_jumps_seen = f.enabled_jumps;
    if (first) {  // one report a fault: the rest are the same jump seen again
      Event e{};
      e.type = Event::Type::kEnabledJump;
      e.axis = axis;
      e.measurement.start_position_rad = a.setup.units.position_from_drive(a.drive.trust().jump_from());
      e.measurement.final_position_rad = a.setup.units.position_from_drive(a.drive.trust().jump_to());
      emit(e);
      fault_axis(index, Reason::kPositionJump, 0);
    }
  }
  if (f.losses != a.losses_seen) {
    a.losses_seen = f.losses;
    Event e{};
    e.type = Event::Type::kFeedbackLost;
    e.axis = axis;
    e.count = a.drive.lost_age_periods();
    e.measurement.elapsed_s = static_cast<double>(e.count) * dt();
    e.measurement.final_position_rad = f.position_rad;
    emit(e);
    // A drive jouled drives (the drive layer quick-stops it): a fault; one left disabled: a report.
    if (a.drive.reaction() != drives::Reaction::kNone || a.phase != Phase::kHolding)
      fault_axis(index, Reason::kFeedbackLost, 0);
  }
  if (f.position_jumps != a.jumps_seen) {
    a.jumps_seen = f.position_jumps;
    a.meter.restart();
    // The power stage was off (or the drive homes): the drive counts from a new origin. A
    // homing's is what it is for; any other must be confirmed before the next move.
    if (a.phase != Phase::kHoming) {
      report_position_jump(index);
      a.position_unverified = true;
    }
    if (a.phase != Phase::kHolding && a.phase != Phase::kHoming)
      finish_move(index, MoveResult::kFault, Reason::kFeedback);
  }
  // The first sample after a boot-up: where the drive now says it is, against where it was.
  if (a.boot_report && f.fresh_tpdos > 0) {
    a.boot_report = false;
    if (std::abs(f.position_rad - a.last_good_rad) > a.setup.position_tolerance_rad) report_position_jump(index);
  }
  if (f.fresh_tpdos > 0) a.last_good_rad = f.position_rad;
}

// jouled commanded Quick Stop: the drive brakes on its own. It rests once it has left Operation
// Enabled (option codes 1-4 end in Switch On Disabled, 5-8 hold in Quick Stop Active) and its
// trusted samples show no motion; then Disable Operation.
void Cycle::run_quick_stop(std::size_t index) noexcept {
  Axis& a = axes_[index];
  const drives::Reaction r = a.drive.reaction();
  if (r != a.last_reaction && r == drives::Reaction::kRested) {
    Event e{};
    e.type = Event::Type::kQuickStopRested;
    e.axis = static_cast<std::uint8_t>(index);
    emit(e);
  }
  a.last_reaction = r;
  if (r != drives::Reaction::kQuickStop) return;
  ++a.quick_stop_cycles;
  const drives::Feedback& f = a.drive.feedback();
  const bool fresh = a.drive.trusted() && a.cycles_since_sample == 0 && !a.two_sources;
  const bool off = f.state == drives::State::kSwitchOnDisabled || f.state == drives::State::kReadyToSwitchOn ||
                   f.state == drives::State::kSwitchedOn || fault_state(f.state);
  const bool still =
      a.drive.trust().has_step() && std::abs(a.setup.units.position_from_drive(a.drive.trust().last_step()) -
                                             a.setup.units.position_from_drive(0)) <= a.setup.position_tolerance_rad;
  const bool resting = fresh && (off || (f.state == drives::State::kQuickStopActive && still));
  a.rest_samples = resting ? a.rest_samples + 1 : 0;
  // Without feedback to tell, the longest a quick stop can take: from the velocity limit at the
  // quick stop deceleration, with half again and half a second to spare (3 s when either is unknown).
  const double v = a.setup.motion.has_velocity() ? a.setup.motion.velocity : 0.0;
  const double q = a.setup.quick_stop_deceleration_rad_s2;
  const double longest_s = v > 0.0 && q > 0.0 ? 1.5 * v / q + 0.5 : 3.0;
  if (a.rest_samples >= kQuickStopRestSamples || static_cast<double>(a.quick_stop_cycles) * dt() > longest_s)
    a.drive.quick_stop_rested();
}

void Cycle::report_position_jump(std::size_t index) noexcept {
  Event e{};
  e.type = Event::Type::kPositionJump;
  e.axis = static_cast<std::uint8_t>(index);
  e.measurement.start_position_rad = axes_[index].last_good_rad;
  e.measurement.final_position_rad = axes_[index].drive.feedback().position_rad;
  emit(e);
}

void Cycle::check_limits(std::size_t index) noexcept {
  Axis& a = axes_[index];
  const drives::Feedback& f = a.drive.feedback();
  const double error = std::abs(a.ref_history[feedback_delay(a)] - f.position_rad);
  if (a.phase == Phase::kHolding) {
    a.current_over = 0;
    return;
  }
  if (a.phase == Phase::kHoming) {  // the drive moves itself, in coordinates not yet trusted
    a.current_over = std::abs(f.current_a) > a.setup.current_limit_a ? a.current_over + 1 : 0;
    if (a.current_over >= kCurrentOverCycles) fault_axis(index, Reason::kCurrentLimit, 0);
    return;
  }
  a.m.max_following_error_rad = std::max(a.m.max_following_error_rad, error);
  if (a.phase == Phase::kStopping && a.pending_result == MoveResult::kFault) return;
  if (error > a.setup.following_error_rad) {
    fault_axis(index, Reason::kFollowingError, 0);
    return;
  }
  const double tol = a.setup.position_tolerance_rad;
  if (f.position_rad < a.setup.position_min_rad - tol || f.position_rad > a.setup.position_max_rad + tol) {
    fault_axis(index, Reason::kPositionLimit, 0);
    return;
  }
  a.current_over = std::abs(f.current_a) > a.setup.current_limit_a ? a.current_over + 1 : 0;
  if (a.current_over >= kCurrentOverCycles) fault_axis(index, Reason::kCurrentLimit, 0);
}

void Cycle::run_axis(std::size_t index, TimePoint now) noexcept {
  Axis& a = axes_[index];
  const drives::Feedback& f = a.drive.feedback();
  flush_emcy(a);
  a.cycles_since_sample = f.tpdos != a.seen_tpdos ? 0 : a.cycles_since_sample + 1;
  a.seen_tpdos = f.tpdos;
  check_feedback(index);
  run_quick_stop(index);
  integrate_energy(a);  // a sample still without its mean current (it did not come)

  // The drive's state machine: faults, and leaving Operation Enabled in the middle of a move.
  if (fault_state(f.state) && f.tpdos > 0 && !a.needs_setup) {
    if (!a.faulted) {
      a.faulted = true;
      if (a.last_error_code == 0) a.last_error_code = 0xFF00;
      fault_axis(index, Reason::kDriveFault, a.last_error_code);
    }
  } else if (a.faulted && !fault_state(f.state)) {
    a.faulted = false;
  }
  const bool controllable = enabled_state(f.state) && !a.lost && !a.needs_setup && a.drive.hold_captured() &&
                            a.drive.trusted() && a.drive.reaction() == drives::Reaction::kNone && !a.two_sources;
  if (!controllable && a.phase != Phase::kHolding)
    finish_move(index, MoveResult::kFault, a.lost ? Reason::kHeartbeatLost : Reason::kNotEnabled);
  if (a.was_controllable && !controllable && f.fresh_tpdos > 0 && !enabled_state(f.state)) {
    Event e{};
    e.type = Event::Type::kLeftEnabled;
    e.axis = static_cast<std::uint8_t>(index);
    e.statusword = f.statusword;
    emit(e);
  }
  // Coming back under control: the reference starts at the position the drive layer captured
  // (checked, after the enable), never at a sample taken on trust.
  if (controllable && !a.was_controllable) {
    a.ref_position = a.setup.units.position_from_drive(a.drive.hold_increments());
    a.ref_history.fill(a.ref_position);
    if (a.drive.coast_step() != 0.0 && a.phase == Phase::kHolding) catch_motion(a);
  }
  a.was_controllable = controllable;

  const drives::EnableStatus es = a.drive.enabler().status();
  if (es != a.last_enable) {
    Event e{};
    e.axis = static_cast<std::uint8_t>(index);
    if (es == drives::EnableStatus::kEnabled) {
      e.type = Event::Type::kEnabled;
      emit(e);
    } else if (es == drives::EnableStatus::kFailed) {
      e.type = Event::Type::kEnableFailed;
      e.failure = a.drive.enabler().failure();
      emit(e);
    }
    a.last_enable = es;
  }

  if (!controllable) {
    a.ref_velocity = a.ref_acceleration = 0.0;  // the position holds; it restarts from the drive's hold
  } else if (a.phase == Phase::kHoming) {
    run_homing(index);
  } else {
    advance_reference(a);
  }
  std::rotate(a.ref_history.rbegin(), a.ref_history.rbegin() + 1, a.ref_history.rend());
  a.ref_history[0] = a.ref_position;
  std::rotate(a.acc_history.rbegin(), a.acc_history.rbegin() + 1, a.acc_history.rend());
  a.acc_history[0] = a.ref_acceleration;
  if (controllable)
    check_limits(index);
  else
    a.ref_history.fill(a.ref_position);

  if (a.disable_after_stop && a.phase == Phase::kHolding) {
    a.drive.disable();
    a.disable_after_stop = false;
  }

  double setpoint = a.ref_position;
  if (a.setup.mode == drives::StreamMode::kCsv) setpoint = controllable ? csv_setpoint(a) : 0.0;
  canopen::Frame rpdo;
  // Homing: the drive ignores the target (it holds where CSP resumes), jouled's reference follows it.
  const bool follow = controllable && a.phase != Phase::kHoming;
  const drives::CycleResult r = a.drive.make_rpdo(setpoint, follow, now, rpdo);
  if (r == drives::CycleResult::kSetpointOutOfRange) {
    ++stats_.setpoint_range_errors;
    if (a.phase != Phase::kHolding && a.phase != Phase::kStopping) fault_axis(index, Reason::kSetpointRange, 0);
  }
  send(rpdo);

  if (a.phase == Phase::kSettling) {
    const double error = std::abs(a.start_rad + a.profile.theta() - f.position_rad);
    const auto timeout_cycles =
        static_cast<std::uint64_t>(std::chrono::duration<double>(a.setup.settle_timeout).count() / dt());
    // At rest within the tolerance for a few samples: the drive interpolates its setpoints a
    // period or two late, and the move's energy runs until it has stopped.
    const bool at_rest =
        error <= a.setup.position_tolerance_rad && std::abs(f.velocity_rad_s) * dt() <= a.setup.position_tolerance_rad;
    a.rest_cycles = at_rest ? a.rest_cycles + 1 : 0;
    if (a.rest_cycles >= kRestCycles) {
      a.m.settled = true;
      finish_move(index, MoveResult::kCompleted, Reason::kNone);
    } else if (++a.settle_cycles > timeout_cycles) {
      finish_move(index, MoveResult::kCompleted, Reason::kNone);
    }
  }

  if (trace_enabled_ || (sample_axes_.load(std::memory_order_acquire) & (AxisMask{1} << index)) != 0) {
    TraceSample s{
        cycle_,
        static_cast<std::uint8_t>(index),
        a.ref_position,
        setpoint,
        f.position_rad,
        f.velocity_rad_s,
        f.current_a,
        f.statusword,
        f.tpdos,
        a.setup.current_mean && f.mean_tpdos == f.tpdos ? f.current_mean_a : std::numeric_limits<double>::quiet_NaN()};
    if (!trace_.push(s)) ++stats_.trace_dropped;
  }
}

// CSV: while the reference moves, the velocity alone: a position loop closed over the bus would
// act on feedback of unknown age (a late TPDO) and push the axis. Once the reference rests, a
// gentle position correction brings the axis onto its target, from this cycle's trusted sample
// only and bounded to a tenth of the velocity limit. Whatever it adds, the setpoint stays within
// the velocity limit.
double Cycle::csv_setpoint(const Axis& a) const noexcept {
  const double limit = a.setup.motion.has_velocity() ? a.setup.motion.velocity : 2094.0 / a.setup.units.gear_ratio;
  const bool resting = a.phase == Phase::kHolding || a.phase == Phase::kSettling;
  double v = a.ref_velocity;
  if (resting) {
    const double gain = std::min(25.0, 0.05 / dt());
    const bool fresh = a.cycles_since_sample == 0 && a.drive.trusted();
    const double bound = 0.1 * limit;
    v = fresh ? std::clamp(gain * (a.ref_position - a.drive.feedback().position_rad), -bound, bound) : 0.0;
  }
  if (!std::isfinite(v)) return 0.0;
  return std::clamp(v, -limit, limit);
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
  for (std::size_t i = 0; i < axes_.size(); ++i) run_axis(i, now);
  if (!kernel_sync_) {
    send(master_.sync().next());  // after the RPDOs, in the same batch
    ++syncs_;
    for (Axis& a : axes_) a.drive.on_sync();  // each drive may answer it
  }
  if (master_node_ != 0 && master_heartbeat_.count() > 0 && now >= next_heartbeat_) {
    // jouled's heartbeat: while it comes, the drives (0x1016) know their master is alive.
    const std::array<std::uint8_t, 1> operational{0x05};
    std::error_code ec;
    const canopen::Frame hb =
        canopen::Frame::data(0x700U + master_node_, operational, canopen::IdFormat::kStandard, ec);
    if (!ec) send(hb);
    next_heartbeat_ = now + master_heartbeat_;
  }
  flush();
  update_bus_state();

  if (shutting_down_ && !shutdown_complete_.load(std::memory_order_relaxed)) {
    ++shutdown_cycles_;
    // Done when every axis is at rest and out of Operation Enabled; a drive that will not leave
    // it is given up on after the timeout, a moving axis never is.
    bool moving = false, enabled = false;
    for (const Axis& a : axes_) {
      moving = moving || a.phase != Phase::kHolding;
      enabled = enabled || (enabled_state(a.drive.feedback().state) && !a.lost);
    }
    const auto limit =
        static_cast<std::uint64_t>(std::chrono::duration<double>(kShutdownDisableTimeout).count() / dt());
    if (!moving && (!enabled || shutdown_cycles_ > limit)) {
      shutdown_complete_.store(true, std::memory_order_release);
      Event e{};
      e.type = Event::Type::kShutdownComplete;
      emit(e);
    }
  }
  publish();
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

std::size_t LatencyHistogram::bin(std::int64_t ns) noexcept {
  const std::int64_t us = std::max<std::int64_t>(0, ns) / 1000;
  if (us < 200) return static_cast<std::size_t>(us);
  if (us < 2000) return 200 + static_cast<std::size_t>((us - 200) / 10);
  if (us < 20000) return 380 + static_cast<std::size_t>((us - 2000) / 100);
  return kBins - 1;
}

std::int64_t LatencyHistogram::upper_ns(std::size_t b) noexcept {
  if (b < 200) return static_cast<std::int64_t>(b + 1) * 1000;
  if (b < 380) return (200 + static_cast<std::int64_t>(b - 199) * 10) * 1000;
  if (b < kBins - 1) return (2000 + static_cast<std::int64_t>(b - 379) * 100) * 1000;
  return std::numeric_limits<std::int64_t>::max();
}

void LatencyHistogram::add(std::int64_t ns) noexcept {
  std::uint32_t& c = counts[bin(ns)];
  if (c < std::numeric_limits<std::uint32_t>::max()) ++c;
  ++total;
  sum_ns += std::max<std::int64_t>(0, ns);
}

std::int64_t LatencyHistogram::quantile_ns(double q) const noexcept {
  std::uint64_t n = 0;
  for (const std::uint32_t c : counts) n += c;
  if (n == 0) return 0;
  const auto rank = static_cast<std::uint64_t>(std::ceil(std::clamp(q, 0.0, 1.0) * static_cast<double>(n)));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < kBins; ++b) {
    seen += counts[b];
    if (seen >= std::max<std::uint64_t>(rank, 1)) return upper_ns(b);
  }
  return upper_ns(kBins - 1);
}

std::string_view to_string(SyncSource source) noexcept {
  return source == SyncSource::kKernel ? "kernel (CAN_BCM)" : "user space";
}

void Cycle::publish() noexcept {
  Status& s = status_.back();
  s.cycle = cycle_;
  s.axis_count = static_cast<std::uint8_t>(axes_.size());
  s.shutting_down = shutting_down_;
  s.bus = bus_state_;
  s.sync_source = kernel_sync_ ? SyncSource::kKernel : SyncSource::kUserSpace;
  stats_.own_syncs = own_syncs_;
  s.bus_stats = master_.bus().stats();
  stats_.cycles = cycle_;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    const Axis& a = axes_[i];
    const drives::Feedback& f = a.drive.feedback();
    AxisStatus& o = s.axes[i];
    o.state = f.state;
    o.statusword = f.statusword;
    o.position_unverified = a.position_unverified;
    o.homed = a.homed;
    o.bus = bus_state_;
    o.enable = a.drive.enabler().status();
    const auto nmt = master_.nmt().state(a.setup.node);
    o.nmt_heard = nmt.has_value();
    o.nmt_state = nmt ? static_cast<std::uint8_t>(*nmt) : 0;
    o.lost = a.lost;
    o.needs_setup = a.needs_setup;
    o.feedback_trusted = a.drive.trusted();
    o.quick_stop = a.drive.reaction();
    o.two_sources = a.two_sources;
    o.phase = a.phase;
    o.move_id = a.move_id;
    o.position_rad = f.position_rad;
    o.velocity_rad_s = f.velocity_rad_s;
    o.current_a = f.current_a;
    o.reference_rad = a.ref_position;
    o.last_error_code = a.last_error_code;
    o.tpdos = f.tpdos;
    o.copper_j = a.total.copper_j;
    o.electrical_j = a.total.electrical_j;
    o.mechanical_j = a.total.mechanical_j;
    o.electrical_noregen_j = a.total.electrical_noregen_j;
    o.mechanical_returned_j = a.mechanical_returned_j;
    o.electrical_returned_j = a.electrical_returned_j;
  }
  s.stats = stats_;
  status_.publish();
}

}  // namespace joule::daemon
