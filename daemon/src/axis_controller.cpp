// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/axis_controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "joule/profiles/from_state.hpp"
#include "joule/profiles/stop_ramp.hpp"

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
// The longest a velocity command's change is spread over to meet the next command.
constexpr double kJogBlendMax_s = 0.25;

bool enabled_state(drives::State s) noexcept { return s == drives::State::kOperationEnabled; }
bool fault_state(drives::State s) noexcept {
  return s == drives::State::kFault || s == drives::State::kFaultReactionActive;
}

EnergyMeterSetup meter_setup(const AxisSetup& s, double period_s) {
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
  e.period_s = period_s;
  return e;
}

// The setup, once its units are known to be usable (before the drive layer takes them).
const AxisSetup& checked(const AxisSetup& setup) {
  if (const std::string bad = setup.units.validate(); !bad.empty()) {
    throw std::invalid_argument("node " + std::to_string(setup.node) + ": " + bad);
  }
  return setup;
}

}  // namespace

AxisController::AxisController(std::size_t index, const AxisSetup& setup, std::chrono::nanoseconds period,
                               AxisPort& port)
    : index_(index),
      period_s_(std::chrono::duration<double>(period).count()),
      port_(port),
      drive_(checked(setup).node, setup.mode, setup.units, setup.current_feedback, setup.layout, setup.enabler),
      s_{setup} {
  s_.meter = EnergyMeter(meter_setup(setup, dt()));
  s_.homed = !setup.needs_homing;
  drive_.stream_current_mean(setup.current_mean);
  drive_.set_period_s(dt());
  // A sample further than the axis can move in a period is not believed: 1.5 times the
  // velocity limit, or 20 000 rpm at the motor without one, plus two increments.
  const double v_motor =
      setup.motion.has_velocity() ? 1.5 * setup.motion.velocity * setup.units.gear_ratio + 0.5 : 2094.0;
  const double inc_per_motor_rad = setup.units.increments_per_revolution / (2.0 * std::numbers::pi);
  drive_.set_max_step(v_motor * dt() * inc_per_motor_rad + 2.0);
  drive_.set_max_velocity(v_motor * inc_per_motor_rad * setup.units.velocity_factor + 2.0);
  const auto timeout = setup.feedback_timeout.count() > 0
                           ? std::chrono::duration<double>(setup.feedback_timeout).count() / dt()
                           : static_cast<double>(kFeedbackTimeoutPeriods);
  drive_.set_feedback_timeout(static_cast<unsigned>(std::clamp(std::ceil(timeout), 1.0, 1e6)));
  // PP: a drive that answers its samples acknowledges a set-point within a few periods.
  s_.ack_timeout_cycles = static_cast<std::uint32_t>(std::clamp(std::ceil(timeout) + 5.0, 10.0, 1e6));
  // Turning when enabled: faster than 2 % of the velocity limit (or 0.1 rad/s) in two agreeing
  // samples; the axis then comes to rest from its motion.
  const double v_turning = std::max(0.1, setup.motion.has_velocity() ? 0.02 * setup.motion.velocity : 0.1);
  // A PP drive holds its own position when enabled: the target stays where it is.
  if (setup.mode != drives::StreamMode::kPp)
    drive_.set_turning_step(v_turning * setup.units.gear_ratio * dt() * inc_per_motor_rad + 2.0, dt());
  drive_.set_quick_stop_supported(setup.quick_stop);
}

void AxisController::emit(Event& e) noexcept {
  e.axis = static_cast<std::uint8_t>(index_);
  port_.emit(e);
}

// --- from the bus

bool AxisController::on_frame(const canopen::Frame& frame, TimePoint now, std::uint64_t syncs) noexcept {
  if (!drive_.on_frame(frame, now)) return false;
  // Each complete sample is integrated as it comes: a cycle that ran late finds two.
  const drives::Feedback& fb = drive_.feedback();
  if (fb.tpdos != s_.last_tpdos && (!s_.setup.current_mean || fb.mean_tpdos == fb.tpdos)) integrate_energy(syncs);
  return true;
}

void AxisController::on_emcy(std::uint16_t error_code, std::uint8_t error_register) noexcept {
  if (error_code != 0) {
    s_.last_error_code = error_code;
    drive_.enabler().set_error_code(error_code);
  }
  // Coalesced per node and code: a flood is one event a cycle for each of its codes, with the count.
  for (std::size_t i = 0; i < s_.emcy_codes; ++i) {
    EmcyTally& t = s_.emcy[i];
    if (t.code == error_code && t.error_register == error_register) {
      if (t.count < UINT32_MAX) ++t.count;
      return;
    }
  }
  if (s_.emcy_codes == s_.emcy.size()) flush_emcy();  // more codes than it tallies: out with these
  s_.emcy[s_.emcy_codes++] = EmcyTally{error_code, error_register, 1};
}

void AxisController::flush_emcy() noexcept {
  for (std::size_t i = 0; i < s_.emcy_codes; ++i) {
    Event e{};
    e.type = Event::Type::kEmcy;
    e.error_code = s_.emcy[i].code;
    e.error_register = s_.emcy[i].error_register;
    e.count = s_.emcy[i].count;
    emit(e);
  }
  s_.emcy_codes = 0;
}

void AxisController::on_boot() noexcept {
  s_.needs_setup = true;
  drive_.reset();  // nothing from before the boot: statusword, position, enabler
  s_.boot_report = true;
  if (!s_.setup.absolute_encoder) s_.position_unverified = true;  // it counts from a new origin
  if (s_.setup.needs_homing) s_.homed = false;
  s_.meter.restart();  // its position counts from a new origin
  Event e{};
  e.type = Event::Type::kBooted;
  emit(e);
}

void AxisController::on_heartbeat_lost() noexcept {
  if (s_.lost) return;
  s_.lost = true;
  Event e{};
  e.type = Event::Type::kHeartbeatLost;
  emit(e);
  fault(Reason::kHeartbeatLost, 0);
}

void AxisController::on_heartbeat_recovered() noexcept {
  if (!s_.lost) return;
  s_.lost = false;
  Event e{};
  e.type = Event::Type::kHeartbeatRecovered;
  emit(e);
}

// --- commands

Reason AxisController::not_ready(Activity what, bool shutting_down) const noexcept {
  if (s_.lost || s_.needs_setup) return Reason::kLost;
  const bool replaceable = what == Activity::kReplace && (s_.phase == Phase::kMoving || s_.phase == Phase::kSettling);
  if (s_.phase != Phase::kHolding && !replaceable) return Reason::kBusy;
  if (s_.two_sources) return Reason::kTwoSources;
  if (!drive_.trusted()) return Reason::kFeedbackLost;
  if (shutting_down) return Reason::kShutdown;
  if (!enabled_state(drive_.feedback().state) || drive_.enabler().status() != drives::EnableStatus::kEnabled)
    return Reason::kNotEnabled;
  if (what != Activity::kHoming && !s_.homed) return Reason::kNotHomed;
  if (what == Activity::kHoming && !drive_.hold_captured()) return Reason::kNotEnabled;
  return Reason::kNone;
}

void AxisController::start_move(std::uint32_t move_id, const profiles::Profile& profile) noexcept {
  begin_move(move_id, profile, s_.ref_position);
}

double AxisController::upcoming_reference(profiles::MotionState& state) const noexcept {
  // What advance_reference() would make of this cycle: the running move's next state, or rest.
  state = {};
  if (s_.phase == Phase::kMoving) {
    const double t = static_cast<double>(s_.move_cycle - s_.profile_cycle) * dt();
    if (s_.jogging && t > s_.profile.duration()) {  // cruising at the commanded velocity
      state.velocity = s_.jog_velocity;
      return s_.ref_position + s_.jog_velocity * dt();
    }
    const profiles::State st = s_.profile.at(std::min(t, s_.profile.duration()));
    state = {st.velocity, st.acceleration};
    return s_.start_rad + st.position;
  }
  if (s_.phase == Phase::kSettling) return s_.start_rad + s_.profile.theta();
  return s_.ref_position;
}

Reason AxisController::plan_replace(profiles::Kind kind, double target_rad, double duration_s,
                                    const profiles::Limits& limits, profiles::Profile& out,
                                    double& start_rad) const noexcept {
  profiles::MotionState state{};
  start_rad = upcoming_reference(state);
  // The drive's own generator cannot be handed a move from a moving state.
  if (profile_position() && s_.phase != Phase::kHolding) return Reason::kInfeasible;
  const profiles::FromStatePlan p =
      profiles::plan_from_state_as(kind, state, {target_rad - start_rad, 0.0}, duration_s, limits);
  if (p.result != profiles::FromStateResult::kOk) return Reason::kInfeasible;
  out = p.profile;
  return Reason::kNone;
}

void AxisController::replace_move(std::uint32_t move_id, const profiles::Profile& profile, double start_rad) noexcept {
  if (s_.phase == Phase::kMoving || s_.phase == Phase::kSettling) finish_move(MoveResult::kReplaced, Reason::kReplaced);
  begin_move(move_id, profile, start_rad);
}

// The acceleration a velocity command changes at: `velocity_commands.acceleration`, else half the
// acceleration limit. Without either it is 0 and the command is refused (no duration to change in).
double AxisController::jog_pace() const noexcept {
  if (s_.setup.jog_acceleration_rad_s2 > 0.0) return s_.setup.jog_acceleration_rad_s2;
  return s_.setup.motion.has_acceleration() ? 0.5 * s_.setup.motion.acceleration : 0.0;
}

Reason AxisController::command_velocity(std::uint32_t move_id, double velocity_rad_s,
                                        std::uint64_t timeout_cycles) noexcept {
  const profiles::Limits& lim = s_.setup.motion;
  if (profile_position()) return Reason::kInfeasible;  // no velocity stream to a PP drive
  if (!std::isfinite(velocity_rad_s) || (lim.has_velocity() && std::abs(velocity_rad_s) > lim.velocity))
    return Reason::kInfeasible;
  profiles::MotionState state{};
  const double start = upcoming_reference(state);
  double T = profiles::velocity_change_duration(state, velocity_rad_s, jog_pace(), lim);
  if (!std::isfinite(T)) return Reason::kInfeasible;
  // Commands that come every so often (a navigation stack's 10-50 Hz) each change the velocity
  // over the time until the next is due: the commands blend into one ramp instead of steps, and
  // the copper of a change falls with its length (∫α² = Δv²/T for a constant α).
  const bool jogging = s_.phase == Phase::kMoving && s_.jogging;
  if (jogging) {
    const double interval_s = static_cast<double>(s_.move_cycle - s_.jog_command_cycle) * dt();
    T = std::max(T, std::min({interval_s, kJogBlendMax_s, 0.5 * static_cast<double>(timeout_cycles) * dt()}));
  }
  const profiles::FromStatePlan p = profiles::plan_velocity_change(state, velocity_rad_s, T, lim);
  if (p.result != profiles::FromStateResult::kOk) return Reason::kInfeasible;
  if (jogging) {  // the jog goes on, replanned from here
    s_.profile = p.profile;
    s_.start_rad = start;
    s_.profile_cycle = s_.move_cycle;
  } else {
    if (s_.phase == Phase::kMoving || s_.phase == Phase::kSettling)
      finish_move(MoveResult::kReplaced, Reason::kReplaced);
    begin_move(move_id, p.profile, start);
    s_.jogging = true;
    Event e{};
    e.type = Event::Type::kJogStarted;
    e.move_id = move_id;
    emit(e);
  }
  s_.jog_velocity = velocity_rad_s;
  s_.jog_command_cycle = s_.move_cycle;
  s_.jog_timed_out = false;
  s_.jog_cycles_left = std::max<std::uint64_t>(timeout_cycles, 1);
  return Reason::kNone;
}

// A jog's watchdog, and its brake before the position limits; each cycle before the reference moves on.
void AxisController::run_jog() noexcept {
  const profiles::Limits& lim = s_.setup.motion;
  if (!s_.jog_timed_out && s_.jog_cycles_left > 0 && --s_.jog_cycles_left == 0) {
    profiles::MotionState state{};
    const double start = upcoming_reference(state);
    const double T = profiles::velocity_change_duration(state, 0.0, jog_pace(), lim);
    const profiles::FromStatePlan p =
        std::isfinite(T) ? profiles::plan_velocity_change(state, 0.0, T, lim) : profiles::FromStatePlan{};
    s_.jog_timed_out = true;
    s_.jog_velocity = 0.0;
    if (p.result != profiles::FromStateResult::kOk) return stop(MoveResult::kStopped, Reason::kVelocityTimeout);
    s_.profile = p.profile;
    s_.start_rad = start;
    s_.profile_cycle = s_.move_cycle;
  }
  // The distance a stop at the limits takes from this state, bounded from above: the
  // acceleration taken back to zero (the velocity it adds), then an S-curve stop.
  if (!lim.has_acceleration()) return;
  const double J = lim.has_jerk() ? lim.jerk : 1e300;
  const double v = s_.ref_velocity, a = s_.ref_acceleration;
  const double reach = v + a * std::abs(a) / (2.0 * J);
  const double speed = std::abs(reach);
  const double brake_rad = std::abs(v) * std::abs(a) / J + speed * lim.acceleration / J +
                           speed * speed / (2.0 * lim.acceleration) + 2.0 * std::abs(v) * dt();
  const bool toward_max = reach > 0.0;
  const double room =
      toward_max ? s_.setup.position_max_rad - s_.ref_position : s_.ref_position - s_.setup.position_min_rad;
  if (speed > 0.0 && room <= brake_rad) stop(MoveResult::kStopped, Reason::kPositionLimit);
}

void AxisController::begin_move(std::uint32_t move_id, const profiles::Profile& profile, double start_rad) noexcept {
  s_.phase = Phase::kMoving;
  s_.move_id = move_id;
  s_.profile = profile;
  s_.start_rad = start_rad;
  s_.move_cycle = 0;
  s_.profile_cycle = 0;
  s_.jogging = false;
  s_.settle_cycles = 0;
  s_.rest_cycles = 0;
  s_.m = MoveMeasurement{};
  s_.m.energy_measured = s_.setup.current_feedback != drives::CurrentFeedback::kNone;
  s_.m.start_position_rad = drive_.feedback().position_rad;
  s_.m.mechanical_uncertainty_j = s_.m.electrical_uncertainty_j = s_.m.electrical_noregen_uncertainty_j =
      s_.meter.boundary_uncertainty_j();
  if (profile_position()) hand_to_drive(start_rad + profile.theta());
}

// PP: the drive's generator gets `target_rad` as a new set-point in this cycle's RPDO.
void AxisController::hand_to_drive(double target_rad) noexcept {
  s_.pp_target_rad = target_rad;
  s_.pp_acks_before = drive_.setpoint_handshake().acknowledged();
  drive_.new_setpoint();
}

void AxisController::enable(TimePoint now) noexcept {
  s_.needs_setup = false;
  s_.faulted = false;
  // Still braking from a quick stop (enabling now would cut it short), or two nodes still answer.
  const bool braking = drive_.reaction() == drives::Reaction::kQuickStop;
  const bool two = s_.two_sources && !drive_.single_source();
  if (braking || two) {
    Event e{};
    e.type = Event::Type::kEnableFailed;
    e.failure.state = drive_.feedback().state;
    e.failure.quick_stop = braking;
    e.failure.two_sources = two;
    emit(e);
    return;
  }
  s_.two_sources = false;
  drive_.enable(now);
}

void AxisController::disable(Reason reason) noexcept {
  if (s_.phase == Phase::kMoving || s_.phase == Phase::kSettling || s_.phase == Phase::kHoming)
    stop(MoveResult::kStopped, reason);
  s_.disable_after_stop = true;
}

void AxisController::stop(MoveResult result, Reason reason) noexcept {
  if (s_.phase == Phase::kHoming) {  // the drive stops its own homing when bit 4 falls
    if (s_.homing_step == HomingStep::kEdge || s_.homing_step == HomingStep::kRunning) {
      s_.pending_result = result;
      s_.pending_reason = reason;
      s_.homing_step = HomingStep::kEnding;
      s_.homing_ending_cycles = 0;
    }
    return;
  }
  if (s_.phase == Phase::kHolding || s_.phase == Phase::kStopping) return;
  s_.pending_result = result;
  s_.pending_reason = reason;
  // Decelerate within the limits; an axis without an acceleration limit stops as hard as its own
  // move accelerated.
  s_.stop_acceleration = s_.setup.motion.has_acceleration()
                             ? s_.setup.motion.acceleration
                             : std::max(s_.profile.peak_acceleration(), std::abs(s_.ref_acceleration));
  if (!(s_.stop_acceleration > 0.0)) s_.stop_acceleration = 1.0;
  s_.stop_jerk = s_.setup.motion.jerk;
  if (profile_position()) {
    // The drive's generator brakes at its deceleration (0x6084, the move's own) and, on its
    // jerk-limited ramp, its profile jerk (0x60A4, the move's own) to where that ramp rests, given
    // as a new set-point taken at once (bit 5); the reference runs the same ramp.
    const bool moving = s_.phase == Phase::kMoving;
    if (moving && s_.profile.peak_acceleration() > 0.0) s_.stop_acceleration = s_.profile.peak_acceleration();
    s_.stop_jerk = moving ? s_.profile.peak_jerk() : std::numeric_limits<double>::infinity();
    // The drive takes this cycle's set-point in the state its generator has reached by now: the
    // plan at this cycle (the reference still holds the last cycle's, advanced after commands).
    const double t = std::min(static_cast<double>(s_.move_cycle - s_.profile_cycle) * dt(), s_.profile.duration());
    const profiles::State now = moving ? s_.profile.at(t) : profiles::State{};
    // A trapezoid's acceleration steps: its brake starts from none.
    if (!std::isfinite(s_.stop_jerk)) s_.ref_acceleration = 0.0;
    // Settling, the drive is at its target already (its generator has ended). A drive whose
    // target goes by SDO is halted instead: it brakes at the same deceleration.
    const double rest =
        s_.start_rad + now.position +
        profiles::stop_ramp_distance({0.0, now.velocity, std::isfinite(s_.stop_jerk) ? now.acceleration : 0.0},
                                     s_.stop_acceleration, s_.stop_jerk);
    if (moving && s_.setup.layout.rpdo_target) hand_to_drive(rest);
    if (moving && !s_.setup.layout.rpdo_target) {
      s_.pp_target_rad = rest;
      drive_.halt();
    }
  }
  s_.phase = Phase::kStopping;
}

// Enabled while it turned: the reference starts with the motor's velocity (the drive layer kept
// the target moving with it) and ramps to rest within the limits; no move, no record.
void AxisController::catch_motion() noexcept {
  s_.ref_velocity = drive_.coast_step() / s_.setup.units.increments_per_rad() / dt();
  s_.ref_acceleration = 0.0;
  s_.phase = Phase::kStopping;
  s_.catching = true;
  s_.move_id = 0;
  s_.move_cycle = 0;
  s_.m = MoveMeasurement{};
  s_.pending_result = MoveResult::kStopped;
  s_.pending_reason = Reason::kNone;
  s_.stop_acceleration = s_.setup.motion.has_acceleration()            ? s_.setup.motion.acceleration
                         : s_.setup.quick_stop_deceleration_rad_s2 > 0 ? s_.setup.quick_stop_deceleration_rad_s2
                                                                       : 10.0 * std::abs(s_.ref_velocity) + 1.0;
  s_.stop_jerk = s_.setup.motion.jerk;
}

void AxisController::finish_move(MoveResult result, Reason reason) noexcept {
  if (s_.phase == Phase::kHolding) return;
  if (s_.catching) {
    s_.catching = false;
    s_.phase = Phase::kHolding;
    s_.ref_velocity = s_.ref_acceleration = 0.0;
    return;
  }
  if (s_.phase == Phase::kHoming) {
    if (s_.homing_step != HomingStep::kDone) end_homing(result, reason);
    return;
  }
  s_.m.final_position_rad = drive_.feedback().position_rad;
  const double boundary = s_.meter.boundary_uncertainty_j();
  s_.m.mechanical_uncertainty_j += boundary;
  s_.m.electrical_uncertainty_j += boundary;
  s_.m.electrical_noregen_uncertainty_j += boundary;
  s_.m.elapsed_s = static_cast<double>(s_.move_cycle) * dt();
  Event e{};
  e.type = Event::Type::kMoveFinished;
  e.move_id = s_.move_id;
  e.result = result;
  e.reason = reason;
  e.error_code = reason == Reason::kDriveFault ? s_.last_error_code : 0;
  e.measurement = s_.m;
  emit(e);
  s_.phase = Phase::kHolding;
  s_.ref_velocity = 0.0;
  s_.ref_acceleration = 0.0;
  s_.move_id = 0;
  s_.jogging = false;
}

void AxisController::fault(Reason reason, std::uint16_t code) noexcept {
  const bool uncontrollable = reason == Reason::kDriveFault || reason == Reason::kHeartbeatLost;
  const drives::State state = drive_.feedback().state;
  const bool powered = state == drives::State::kOperationEnabled || state == drives::State::kQuickStopActive;
  if (uncontrollable) {
    finish_move(MoveResult::kFault, reason);
    s_.ref_position = s_.setup.units.position_from_drive(drive_.hold_increments());
  } else if (needs_quick_stop(reason) && (powered || drive_.reaction() != drives::Reaction::kNone)) {
    // The drive brakes on its own encoder: the move ends here, its record with what it cost so far.
    if (drive_.reaction() == drives::Reaction::kNone) {
      drive_.quick_stop();
      s_.rest_samples = 0;
      s_.quick_stop_cycles = 0;
      Event e{};
      e.type = Event::Type::kQuickStop;
      e.reason = reason;
      emit(e);
    }
    // A fault that already stops it stays the move's reason: this one follows from it.
    const bool first = !(s_.phase == Phase::kStopping && s_.pending_result == MoveResult::kFault);
    finish_move(MoveResult::kFault, first ? reason : s_.pending_reason);
    s_.ref_velocity = s_.ref_acceleration = 0.0;
  } else if (s_.phase == Phase::kStopping) {
    s_.pending_result = MoveResult::kFault;
    s_.pending_reason = reason;
  } else {
    stop(MoveResult::kFault, reason);
  }
  if (reason == Reason::kDriveFault) {
    Event e{};
    e.type = Event::Type::kDriveFault;
    e.error_code = code;
    emit(e);
  }
  port_.axis_faulted(index_, reason);
}

// --- the step

drives::CycleResult AxisController::step(const AxisTick& tick, canopen::Frame& rpdo) noexcept {
  const drives::Feedback& f = drive_.feedback();
  flush_emcy();
  s_.cycles_since_sample = f.tpdos != s_.seen_tpdos ? 0 : s_.cycles_since_sample + 1;
  s_.seen_tpdos = f.tpdos;
  check_feedback();
  run_quick_stop();
  integrate_energy(tick.syncs);  // a sample still without its mean current (it did not come)
  const bool controllable = track_state();
  report_enable();

  if (!controllable) {
    s_.ref_velocity = s_.ref_acceleration = 0.0;  // the position holds; it restarts from the drive's hold
  } else if (s_.phase == Phase::kHoming) {
    run_homing(tick.shutting_down);
  } else {
    advance_reference();
  }
  s_.ref_history.push(s_.ref_position);
  std::rotate(s_.acc_history.rbegin(), s_.acc_history.rbegin() + 1, s_.acc_history.rend());
  s_.acc_history[0] = s_.ref_acceleration;
  if (controllable)
    check_limits();
  else
    s_.ref_history.fill(s_.ref_position);

  if (s_.disable_after_stop && s_.phase == Phase::kHolding) {
    drive_.disable();
    s_.disable_after_stop = false;
  }

  s_.setpoint = s_.ref_position;
  if (s_.setup.mode == drives::StreamMode::kCsv) s_.setpoint = controllable ? csv_setpoint() : 0.0;
  if (profile_position() && controllable) run_profile_position();
  // Homing: the drive ignores the target (it holds where CSP resumes), jouled's reference follows it.
  const bool follow = controllable && s_.phase != Phase::kHoming;
  const drives::CycleResult r = drive_.make_rpdo(s_.setpoint, follow, tick.now, rpdo);
  if (r == drives::CycleResult::kSetpointOutOfRange && s_.phase != Phase::kHolding && s_.phase != Phase::kStopping)
    fault(Reason::kSetpointRange, 0);
  if (s_.phase == Phase::kSettling) check_settled();
  return r;
}

// PP, each cycle: the RPDO carries the generator's target while the drive runs it (the reference
// is what the drive's trapezoid should do, for the following error); a set-point the drive does
// not acknowledge faults the axis; the first sample that shows it reached times the drive's move.
void AxisController::run_profile_position() noexcept {
  const bool running = s_.phase == Phase::kMoving || s_.phase == Phase::kSettling || s_.phase == Phase::kStopping;
  if (running) s_.setpoint = s_.pp_target_rad;
  const drives::NewSetpointHandshake& h = drive_.setpoint_handshake();
  if (running && h.waiting() && h.raised_cycles() > s_.ack_timeout_cycles) {
    fault(Reason::kNotAcknowledged, 0);
    return;
  }
  const drives::Feedback& f = drive_.feedback();
  if ((s_.phase == Phase::kMoving || s_.phase == Phase::kSettling) && std::isnan(s_.m.drive_duration_s) &&
      s_.cycles_since_sample == 0 && h.acknowledged() > s_.pp_acks_before && !h.waiting() &&
      (f.statusword & drives::statusword::kTargetReached) != 0 &&
      std::abs(f.position_rad - s_.pp_target_rad) <= s_.setup.position_tolerance_rad) {
    s_.m.drive_duration_s = static_cast<double>(std::max<std::uint64_t>(s_.move_cycle, 1) - 1) * dt();
  }
}

bool AxisController::track_state() noexcept {
  const drives::Feedback& f = drive_.feedback();
  // The drive's state machine: faults, and leaving Operation Enabled in the middle of a move.
  if (fault_state(f.state) && f.tpdos > 0 && !s_.needs_setup) {
    if (!s_.faulted) {
      s_.faulted = true;
      if (s_.last_error_code == 0) s_.last_error_code = 0xFF00;
      fault(Reason::kDriveFault, s_.last_error_code);
    }
  } else if (s_.faulted && !fault_state(f.state)) {
    s_.faulted = false;
  }
  const bool controllable = enabled_state(f.state) && !s_.lost && !s_.needs_setup && drive_.hold_captured() &&
                            drive_.trusted() && drive_.reaction() == drives::Reaction::kNone && !s_.two_sources;
  if (!controllable && s_.phase != Phase::kHolding)
    finish_move(MoveResult::kFault, s_.lost ? Reason::kHeartbeatLost : Reason::kNotEnabled);
  if (s_.was_controllable && !controllable && f.fresh_tpdos > 0 && !enabled_state(f.state)) {
    Event e{};
    e.type = Event::Type::kLeftEnabled;
    e.statusword = f.statusword;
    emit(e);
  }
  // Coming back under control: the reference starts at the position the drive layer captured
  // (checked, after the enable), never at a sample taken on trust.
  if (controllable && !s_.was_controllable) {
    s_.ref_position = s_.setup.units.position_from_drive(drive_.hold_increments());
    s_.ref_history.fill(s_.ref_position);
    if (drive_.coast_step() != 0.0 && s_.phase == Phase::kHolding) catch_motion();
  }
  s_.was_controllable = controllable;
  return controllable;
}

void AxisController::report_enable() noexcept {
  const drives::EnableStatus es = drive_.enabler().status();
  if (es == s_.last_enable) return;
  Event e{};
  if (es == drives::EnableStatus::kEnabled) {
    e.type = Event::Type::kEnabled;
    emit(e);
  } else if (es == drives::EnableStatus::kFailed) {
    e.type = Event::Type::kEnableFailed;
    e.failure = drive_.enabler().failure();
    emit(e);
  }
  s_.last_enable = es;
}

void AxisController::advance_reference() noexcept {
  const double h = dt();
  if (s_.phase == Phase::kMoving && s_.jogging) run_jog();  // its watchdog; it may brake (kStopping)
  switch (s_.phase) {
    case Phase::kHolding:
    case Phase::kHoming:  // the drive moves itself (run_homing)
      s_.ref_velocity = 0.0;
      s_.ref_acceleration = 0.0;
      break;
    case Phase::kMoving: {
      const double t = static_cast<double>(s_.move_cycle - s_.profile_cycle) * h;
      if (s_.jogging && t > s_.profile.duration()) {  // at the commanded velocity until the next command
        if (s_.jog_timed_out) {
          finish_move(MoveResult::kStopped, Reason::kVelocityTimeout);
          return;
        }
        s_.ref_position += s_.jog_velocity * h;
        s_.ref_velocity = s_.jog_velocity;
        s_.ref_acceleration = 0.0;
        break;
      }
      const profiles::State st = s_.profile.at(t);
      s_.ref_position = s_.start_rad + st.position;
      s_.ref_velocity = st.velocity;
      s_.ref_acceleration = st.acceleration;
      if (!s_.jogging && t >= s_.profile.duration()) s_.phase = Phase::kSettling;
      break;
    }
    case Phase::kSettling:
      s_.ref_position = s_.start_rad + s_.profile.theta();
      s_.ref_velocity = 0.0;
      s_.ref_acceleration = 0.0;
      break;
    case Phase::kStopping: {
      // Brake to rest (profiles/stop_ramp.hpp), jerk-limited, from the reference state.
      const profiles::RampState next = profiles::stop_ramp_step({s_.ref_position, s_.ref_velocity, s_.ref_acceleration},
                                                                s_.stop_acceleration, s_.stop_jerk, h);
      s_.ref_position = next.position;
      s_.ref_velocity = next.velocity;
      s_.ref_acceleration = next.acceleration;
      if (next.at_rest() && profile_position() && !s_.catching) s_.ref_position = s_.pp_target_rad;
      if (next.at_rest()) {
        ++s_.move_cycle;
        finish_move(s_.pending_result, s_.pending_reason);
        return;
      }
      break;
    }
  }
  if (s_.phase != Phase::kHolding) ++s_.move_cycle;
}

void AxisController::check_limits() noexcept {
  const drives::Feedback& f = drive_.feedback();
  // The reference the latest feedback sample belongs to: the pipeline delay, plus the SYNCs the
  // drive still owes an answer (a late answer is older than it looks; a starved drive answers
  // many at once) or the cycles since that sample came. Which of those references it is, the
  // SYNC count cannot say (a lost answer counts as one owed), so the error is the distance to
  // the span of them all; a drive that does not follow leaves it within the feedback timeout.
  // PP: the drive's generator starts at the SYNC after the set-point, as a CSV drive's velocity does.
  const std::size_t base =
      s_.setup.mode == drives::StreamMode::kCsp ? kCspFeedbackDelayCycles : kCsvFeedbackDelayCycles;
  const std::size_t owed = std::max<std::size_t>(
      static_cast<std::size_t>(std::min<std::uint64_t>(s_.cycles_since_sample, RefHistory::kSize)),
      drive_.unanswered_syncs());
  const double error = s_.ref_history.distance(f.position_rad, base, base + owed);
  if (s_.phase == Phase::kHolding) {
    s_.current_over = 0;
    return;
  }
  if (s_.phase == Phase::kHoming) {  // the drive moves itself, in coordinates not yet trusted
    s_.current_over = std::abs(f.current_a) > s_.setup.current_limit_a ? s_.current_over + 1 : 0;
    if (s_.current_over >= kCurrentOverCycles) fault(Reason::kCurrentLimit, 0);
    return;
  }
  s_.m.max_following_error_rad = std::max(s_.m.max_following_error_rad, error);
  if (s_.phase == Phase::kStopping && s_.pending_result == MoveResult::kFault) return;
  if (error > s_.setup.following_error_rad) {
    fault(Reason::kFollowingError, 0);
    return;
  }
  const double tol = s_.setup.position_tolerance_rad;
  if (f.position_rad < s_.setup.position_min_rad - tol || f.position_rad > s_.setup.position_max_rad + tol) {
    fault(Reason::kPositionLimit, 0);
    return;
  }
  s_.current_over = std::abs(f.current_a) > s_.setup.current_limit_a ? s_.current_over + 1 : 0;
  if (s_.current_over >= kCurrentOverCycles) fault(Reason::kCurrentLimit, 0);
}

// At rest within the tolerance for a few samples: the drive interpolates its setpoints a period
// or two late, and the move's energy runs until it has stopped.
void AxisController::check_settled() noexcept {
  const drives::Feedback& f = drive_.feedback();
  const double error = std::abs(s_.start_rad + s_.profile.theta() - f.position_rad);
  const auto timeout_cycles =
      static_cast<std::uint64_t>(std::chrono::duration<double>(s_.setup.settle_timeout).count() / dt());
  const bool reached = !profile_position() || (f.statusword & drives::statusword::kTargetReached) != 0;
  const bool at_rest = reached && error <= s_.setup.position_tolerance_rad &&
                       std::abs(f.velocity_rad_s) * dt() <= s_.setup.position_tolerance_rad;
  s_.rest_cycles = at_rest ? s_.rest_cycles + 1 : 0;
  if (s_.rest_cycles >= kRestCycles) {
    s_.m.settled = true;
    finish_move(MoveResult::kCompleted, Reason::kNone);
  } else if (++s_.settle_cycles > timeout_cycles) {
    finish_move(MoveResult::kCompleted, Reason::kNone);
  }
}

// CSV: while the reference moves, the velocity alone: a position loop closed over the bus would
// act on feedback of unknown age (a late TPDO) and push the axis (tried: with a gain of 25/s on the
// delay-compensated reference, a starved emulator's late samples made the correction spike and a
// move cost 5.6 times its energy). Once the reference rests, a
// gentle position correction brings the axis onto its target, from this cycle's trusted sample
// only and bounded to a tenth of the velocity limit. Whatever it adds, the setpoint stays within
// the velocity limit.
double AxisController::csv_setpoint() const noexcept {
  const double limit = s_.setup.motion.has_velocity() ? s_.setup.motion.velocity : 2094.0 / s_.setup.units.gear_ratio;
  const bool resting = s_.phase == Phase::kHolding || s_.phase == Phase::kSettling;
  double v = s_.ref_velocity;
  if (resting) {
    const double gain = std::min(25.0, 0.05 / dt());
    const bool fresh = s_.cycles_since_sample == 0 && drive_.trusted();
    const double bound = 0.1 * limit;
    v = fresh ? std::clamp(gain * (s_.ref_position - drive_.feedback().position_rad), -bound, bound) : 0.0;
  }
  if (!std::isfinite(v)) return 0.0;
  return std::clamp(v, -limit, limit);
}

// --- what it shows

bool AxisController::enabled_and_heard() const noexcept { return enabled_state(drive_.feedback().state) && !s_.lost; }

void AxisController::publish(AxisStatus& o) const noexcept {
  const drives::Feedback& f = drive_.feedback();
  o.state = f.state;
  o.statusword = f.statusword;
  o.position_unverified = s_.position_unverified;
  o.homed = s_.homed;
  o.enable = drive_.enabler().status();
  o.lost = s_.lost;
  o.needs_setup = s_.needs_setup;
  o.feedback_trusted = drive_.trusted();
  o.quick_stop = drive_.reaction();
  o.two_sources = s_.two_sources;
  o.phase = s_.phase;
  o.jogging = s_.jogging;
  o.move_id = s_.move_id;
  o.position_rad = f.position_rad;
  o.velocity_rad_s = f.velocity_rad_s;
  o.current_a = f.current_a;
  o.reference_rad = s_.ref_position;
  o.reference_velocity_rad_s = s_.ref_velocity;
  o.reference_acceleration_rad_s2 = s_.ref_acceleration;
  o.last_error_code = s_.last_error_code;
  o.tpdos = f.tpdos;
  o.copper_j = s_.total.copper_j;
  o.electrical_j = s_.total.electrical_j;
  o.mechanical_j = s_.total.mechanical_j;
  o.electrical_noregen_j = s_.total.electrical_noregen_j;
  o.mechanical_returned_j = s_.mechanical_returned_j;
  o.electrical_returned_j = s_.electrical_returned_j;
}

TraceSample AxisController::trace(std::uint64_t cycle) const noexcept {
  const drives::Feedback& f = drive_.feedback();
  return TraceSample{
      cycle,
      static_cast<std::uint8_t>(index_),
      s_.ref_position,
      s_.setpoint,
      f.position_rad,
      f.velocity_rad_s,
      f.current_a,
      f.statusword,
      f.tpdos,
      s_.setup.current_mean && f.mean_tpdos == f.tpdos ? f.current_mean_a : std::numeric_limits<double>::quiet_NaN()};
}

}  // namespace joule::daemon
