// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/virtual_drive.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>

#include <nlohmann/json.hpp>

#include "joule/canopen/little_endian.hpp"
#include "joule/vdrive/cia402_slave.hpp"

namespace joule::vdrive {

using namespace joule::canopen;
using namespace joule::canopen::slave;
using namespace joule::drives;
namespace dod = joule::drives::od;

std::error_code VirtualDrive::DelayBus::send(const Frame& frame) noexcept {
  if (silent) return {};
  if (delay.count() == 0) return inner_.send(frame);
  try {
    queue_.emplace_back(now + delay, frame);
  } catch (...) {
    return std::make_error_code(std::errc::not_enough_memory);
  }
  return {};
}

void VirtualDrive::DelayBus::flush(TimePoint t) {
  while (!queue_.empty() && queue_.front().first <= t) {
    if (!silent) (void)inner_.send(queue_.front().second);
    queue_.pop_front();
  }
}

VirtualDrive::VirtualDrive(Bus& bus, const VirtualDriveConfig& config)
    : config_(config),
      bus_(bus),
      sdo_bus_(bus),
      sdo_(sdo_bus_, config.node, od_),
      nmt_(bus, config.node, od_),
      pdo_(bus, config.node, od_),
      emcy_(bus, config.node, od_),
      servo_(config.motor,
             tuned_for_encoder(config.tuning, config.motor, config.increments_per_revolution, config.rated_current_a)),
      homing_(config.switches) {
  if (config_.dc_link) link_member_ = config_.dc_link->join();
  build_dictionary();
  for (const std::uint16_t index : config_.hidden_objects) od_.remove(index);
  if (!config_.eds.empty()) take_from_eds(config_.eds);
  nmt_.on_reset = [this](NmtCommand c) {
    if (c == NmtCommand::kResetNode) {
      state_ = State::kSwitchOnDisabled;
      fault_ = false;
      homing_.reset();
      power_off();
    }
  };
  pdo_.on_error = [this](std::uint16_t code) { emcy_.raise(code, error_register::kCommunication, sdo_bus_.now); };
}

double VirtualDrive::period_s() const noexcept {
  // Outside the interpolated modes nothing says a SYNC is one 0x60C2 period: the SYNC interval
  // the master gave in 0x1006 is, where it gave one.
  const auto mode = static_cast<drives::Mode>(od_.get_int(dod::kModesOfOperationDisplay, 0));
  const bool interpolated =
      mode == drives::Mode::kCyclicSynchronousPosition || mode == drives::Mode::kCyclicSynchronousVelocity ||
      mode == drives::Mode::kCyclicSynchronousTorque || mode == drives::Mode::kInterpolatedPosition;
  if (const auto cycle_us = od_.get_int(canopen::od::kCommunicationCyclePeriod, 0); !interpolated && cycle_us > 0)
    return static_cast<double>(cycle_us) * 1e-6;
  const auto value = static_cast<double>(od_.get_int(dod::kInterpolationTimePeriod, 1));
  const auto index = static_cast<int>(od_.get_int(dod::kInterpolationTimePeriod, 2));
  const double p = value * std::pow(10.0, index);
  return p > 0.0 ? p : 1e-3;
}

void VirtualDrive::boot(TimePoint now) {
  sdo_bus_.now = now;
  state_ = State::kSwitchOnDisabled;  // transition 1: the virtual drive's self-test is instant
  nmt_.boot(now);
}

void VirtualDrive::raise_fault(std::uint16_t code, TimePoint now) {
  if (fault_) return;
  fault_ = true;
  fault_code_ = code;
  od_.set_int(dod::kErrorCode, 0, code);
  const std::uint8_t reg = (code & 0xF000) == 0x2000 ? error_register::kCurrent : error_register::kDeviceProfile;
  emcy_.raise(code, reg, now);
}

void VirtualDrive::on_frame(const Frame& frame, TimePoint now) {
  sdo_bus_.now = now;
  if (sdo_bus_.silent) return;  // a crashed node hears nothing
  if (config_.real_time) advance_to(now);
  const unsigned master = heartbeat_consumer().node;
  if (master != 0 && frame.kind() == canopen::FrameKind::kData && frame.id() == 0x700U + master && frame.dlc() >= 1) {
    master_heard_ = now;
    master_armed_ = true;
    if (master_lost_) {
      master_lost_ = false;
      emcy_.clear(now);
    }
  }
  if (sdo_.on_frame(frame, now)) return;
  if (nmt_.on_frame(frame, now)) return;
  if (frame.id() == cob::kSync && frame.kind() == FrameKind::kData) ++syncs_received_;
  if (config_.real_time && frame.id() == cob::kSync && nmt_.state() == NmtState::kOperational) {
    // The mean current of the period that this SYNC ends, for the TPDO it triggers.
    if (current_steps_ > 0) mean_current_a_ = current_sum_ / current_steps_;
    current_sum_ = 0.0;
    current_steps_ = 0;
  }
  const bool operational = nmt_.state() == NmtState::kOperational;
  if (pdo_.on_frame(frame, now, operational) && frame.id() == cob::kSync) step_sync(now);
}

// The CiA 402 state machine's step: the controlword against what the drive knows (a fault, a
// finished fault reaction or quick stop, a fault reset's rising edge).
void VirtualDrive::advance_state(TimePoint now) {
  SlaveEvents e;
  e.fault = fault_;
  e.fault_reaction_done = state_ == State::kFaultReactionActive;
  e.quick_stop_done = state_ == State::kQuickStopActive && std::abs(motor().velocity_rad_s()) < 1e-3;
  e.quick_stop_option = static_cast<std::int16_t>(od_.get_int(dod::kQuickStopOptionCode, 0));
  const bool bit7 = (last_controlword_ & 0x80) != 0;
  e.fault_reset_edge = bit7 && !prev_bit7_;
  prev_bit7_ = bit7;
  if (state_ == State::kFault && e.fault_reset_edge) {
    fault_ = false;  // the fault is cleared by the reset (injected faults do not persist)
    e.fault = false;
    od_.set_int(dod::kErrorCode, 0, 0);
    emcy_.clear(now);
  }
  state_ = slave_next_state(state_, last_controlword_, e);
}

// The interpolation period the targets come at. On its own clock the drive measures the SYNC
// interval (the median of the last three, so one late SYNC does not count) and, where 0x60C2 says
// otherwise by more than a fifth (a master that left it at its default), follows the targets at
// the interval they really come at, as drives that synchronise to the SYNC do: a target is reached
// over the time until the next one, not in 0x60C2 and then waited at. SYNC-stepped, each SYNC is
// one 0x60C2 period by definition.
double VirtualDrive::interpolation_period_s(TimePoint now) noexcept {
  const double configured = period_s();
  if (!config_.real_time) return configured;
  if (last_sync_at_ != TimePoint{}) {
    sync_intervals_s_[sync_interval_count_++ % sync_intervals_s_.size()] =
        std::chrono::duration<double>(now - last_sync_at_).count();
  }
  last_sync_at_ = now;
  if (sync_interval_count_ < sync_intervals_s_.size()) return configured;
  std::array<double, 3> v = sync_intervals_s_;
  std::sort(v.begin(), v.end());
  const double measured = v[1];
  if (!(measured > 0.0) || measured > 1.0) return configured;  // a pause, not a period
  return std::abs(measured - configured) > 0.2 * configured ? measured : configured;
}

namespace {
MotorEnergy minus(const MotorEnergy& a, const MotorEnergy& b) noexcept {
  return {a.copper_j - b.copper_j,
          a.electrical_j - b.electrical_j,
          a.electrical_noregen_j - b.electrical_noregen_j,
          a.mechanical_j - b.mechanical_j,
          a.viscous_j - b.viscous_j,
          a.coulomb_j - b.coulomb_j,
          a.load_j - b.load_j};
}
}  // namespace

// 0x2003's window, at each SYNC before the period's physics: a changed target opens it, and it
// closes at the first SYNC of a rest that lasts (the target unchanged, the motor still).
void VirtualDrive::track_move_truth(double period_s) noexcept {
  MoveWindow& w = window_;
  const std::int64_t p = od_.get_int(dod::kTargetPosition, 0), v = od_.get_int(dod::kTargetVelocity, 0);
  const bool position_changed = p != w.position_target, changed = position_changed || v != w.velocity_target;
  w.position_target = p;
  w.velocity_target = v;
  const MotorEnergy& e = motor().energy();
  if (!w.active) {
    if (!changed || state_ != State::kOperationEnabled) return;
    const MoveTruth last = w.latched;
    w = MoveWindow{};
    w.active = true;
    w.position_target = p;
    w.velocity_target = v;
    w.start = w.at_rest = e;
    w.kinetic_start_j = w.kinetic_at_rest_j = motor().kinetic_j();
    w.position_start_rad = w.position_at_rest_rad = motor().position_rad();
    w.latched = last;
    return;
  }
  // At rest: the target unchanged and the motor below a hundredth of the move's top speed, for
  // 50 ms (three SYNCs at least), so that a slow start on a coarse encoder, whose target stays for
  // a few SYNCs while the motor follows the last step, does not end the move.
  const double increment_rad = 2.0 * std::numbers::pi / config_.increments_per_revolution;
  w.travelled = w.travelled || std::abs(motor().position_rad() - w.position_start_rad) >= 10.0 * increment_rad;
  const double speed = std::abs(motor().velocity_rad_s());
  w.peak_speed_rad_s = std::max(w.peak_speed_rad_s, speed);
  // (A position target must stay; a velocity target, which a master's position correction keeps
  // nudging by an increment per second, must be as slow as the motor.)
  const double slow = 0.01 * w.peak_speed_rad_s + 1e-9;
  const bool resting = speed <= slow && !position_changed &&
                       std::abs(static_cast<double>(v)) * increment_rad <= std::max(slow, increment_rad);
  if (!resting) {
    w.rest_syncs = 0;
  } else if (w.rest_syncs++ == 0) {
    w.at_rest = e;
    w.kinetic_at_rest_j = motor().kinetic_j();
    w.elapsed_at_rest_s = w.elapsed_s;
    w.position_at_rest_rad = motor().position_rad();
  }
  if (w.rest_syncs >= std::max(3, static_cast<int>(std::ceil(0.05 / period_s)))) {
    w.active = false;
    // Less than ten increments of travel is a servo holding (a CSV master's position correction),
    // not a move: the last move's truth stays.
    if (w.travelled) {
      w.latched = MoveTruth{minus(w.at_rest, w.start), w.kinetic_at_rest_j - w.kinetic_start_j, w.elapsed_at_rest_s,
                            w.latched.moves + 1, false};
    }
    w.latched.running = false;
  }
  w.elapsed_s += period_s;
}

VirtualDrive::MoveTruth VirtualDrive::move_truth() const noexcept {
  const MoveWindow& w = window_;
  if (!w.active || !w.travelled) return w.latched;  // (a window that may yet prove to be holding: the last move)
  return MoveTruth{minus(motor().energy(), w.start), motor().kinetic_j() - w.kinetic_start_j, w.elapsed_s,
                   w.latched.moves, true};
}

void VirtualDrive::step_sync(TimePoint now) {
  const double T = interpolation_period_s(now);
  advance_state(now);
  track_move_truth(T);
  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  const auto mode = static_cast<drives::Mode>(od_.get_int(dod::kModesOfOperationDisplay, 0));
  if (state_ != State::kOperationEnabled && homing_.active()) {
    homing_.reset();  // leaving Operation Enabled interrupts a homing
    homing_moving_ = false;
  }
  if (state_ == State::kOperationEnabled) {
    // A new mode starts from where the motor is, at rest; homing starts afresh in its mode.
    const bool mode_changed = was_enabled_ && mode != active_mode_;
    if (!was_enabled_ || power_off_at_s_ >= 0.0 || mode_changed) servo_.hold();
    if (mode_changed || !was_enabled_) {
      homing_.reset();
      homing_moving_ = false;
      prev_home_bit4_ = (last_controlword_ & controlword::kHomingOperationStart) != 0;
    }
    active_mode_ = mode;
    power_off_at_s_ = -1.0;
    was_enabled_ = true;
    if (mode == drives::Mode::kHoming) {
      step_homing(last_controlword_);
    } else if (mode == drives::Mode::kCyclicSynchronousPosition) {
      servo_.set_position_target(static_cast<double>(od_.get_int(dod::kTargetPosition, 0)) / inc_per_rad + origin_rad_,
                                 T);
    } else if (mode == drives::Mode::kCyclicSynchronousVelocity) {
      servo_.set_velocity_target(static_cast<double>(od_.get_int(dod::kTargetVelocity, 0)) / inc_per_rad, T);
    } else if (mode == drives::Mode::kProfileVelocity) {
      const double target = static_cast<double>(od_.get_int(dod::kTargetVelocity, 0)) / inc_per_rad;
      const double a = static_cast<double>(od_.get_int(dod::kProfileAcceleration, 0)) / inc_per_rad;
      servo_.set_velocity_target(pv_.step(target, a, T));
    } else if (mode == drives::Mode::kProfilePosition) {
      const bool jerk_limited = od_.find(dod::kMotionProfileType, 0) != nullptr &&
                                od_.get_int(dod::kMotionProfileType, 0) == motion_profile_type::kJerkLimitedRamp &&
                                od_.find(dod::kProfileJerk, 1) != nullptr;
      const ProfilePosition::Parameters p{
          static_cast<double>(od_.get_int(dod::kProfileVelocity, 0)) / inc_per_rad,
          static_cast<double>(od_.get_int(dod::kProfileAcceleration, 0)) / inc_per_rad,
          static_cast<double>(od_.get_int(dod::kProfileDeceleration, 0)) / inc_per_rad,
          jerk_limited ? static_cast<double>(od_.get_int(dod::kProfileJerk, 1)) / inc_per_rad : 0.0};
      const double target = static_cast<double>(od_.get_int(dod::kTargetPosition, 0)) / inc_per_rad;
      const bool had = pp_.setpoint_acknowledged();
      servo_.set_position_target(pp_.step(last_controlword_, target, origin_rad_, p, T), T, false);
      if (!had && pp_.setpoint_acknowledged()) setpoint_sync_ = syncs_received_;
    }
  } else if (state_ == State::kQuickStopActive) {
    const double a = static_cast<double>(od_.get_int(dod::kQuickStopDeceleration, 0)) / inc_per_rad;
    const double v = motor().velocity_rad_s();
    servo_.set_velocity_target(v - std::clamp(v, -a * T, a * T));
  } else {
    power_off();
    was_enabled_ = false;
    pv_.reset();
  }
  if (state_ != State::kOperationEnabled || mode != drives::Mode::kProfilePosition)
    pp_.follow(motor().position_rad());  // pp starts from where the motor is
  if (!config_.real_time) {
    const int steps = static_cast<int>(std::clamp(std::round(T * config_.servo_rate_hz), 1.0, 1e5));
    current_sum_ = 0.0;
    current_steps_ = 0;
    servo_steps(steps, T / steps, now);
    mean_current_a_ = current_sum_ / steps;
  }
  time_s_ += T;

  check_following_error(mode, now);
}

// Following error: outside the window (0x6065) for longer than 0x6066 is a fault.
void VirtualDrive::check_following_error(drives::Mode mode, TimePoint now) {
  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  // A drive without 0x6065 (its EDS lacks it) has no following-error check of its own.
  if (od_.find(dod::kFollowingErrorWindow, 0) == nullptr) return;
  if (state_ == State::kOperationEnabled &&
      (mode == drives::Mode::kCyclicSynchronousPosition || mode == drives::Mode::kProfilePosition)) {
    const double window = static_cast<double>(od_.get_int(dod::kFollowingErrorWindow, 0)) / inc_per_rad;
    if (std::abs(servo_.following_error_rad()) > window) {
      if (following_error_since_s_ < 0.0) following_error_since_s_ = time_s_;
      if (time_s_ - following_error_since_s_ >=
          static_cast<double>(od_.get_int(dod::kFollowingErrorTimeOut, 0)) / 1000.0) {
        raise_fault(0x8611, now);
      }
    } else {
      following_error_since_s_ = -1.0;
    }
  }
}

void VirtualDrive::power_off() {
  const BrakeConfig& b = config_.brake;
  if (b.torque_nm > 0.0 && b.power_off_delay.count() > 0 && servo_.enabled()) {
    // The drive manages its brake: it holds the motor where it is while the brake closes.
    if (power_off_at_s_ < 0.0) {
      servo_.hold();
      power_off_at_s_ = brake_clock_s_ + std::chrono::duration<double>(b.power_off_delay).count();
    }
    return;
  }
  servo_.release();
}

void VirtualDrive::update_brake(double dt) {
  const BrakeConfig& b = config_.brake;
  brake_clock_s_ += dt;
  if (power_off_at_s_ >= 0.0 && brake_clock_s_ >= power_off_at_s_) {
    servo_.release();
    power_off_at_s_ = -1.0;
  }
  if (b.torque_nm <= 0.0) return;
  const auto outputs = static_cast<std::uint32_t>(od_.get_int(dod::kDigitalOutputs, 1));
  const auto mask = static_cast<std::uint32_t>(od_.get_int(dod::kDigitalOutputs, 2));
  const bool set_brake = (outputs & mask & 1U) != 0;
  const bool controlled =
      power_off_at_s_ < 0.0 && (state_ == State::kOperationEnabled || state_ == State::kQuickStopActive);
  const bool release = servo_.enabled() && controlled && !set_brake;
  if (release != brake_release_command_) {
    brake_release_command_ = release;
    brake_switched_at_s_ = brake_clock_s_;
  }
  const double since = brake_clock_s_ - brake_switched_at_s_;
  const bool open = release ? since >= std::chrono::duration<double>(b.release).count()
                            : since < std::chrono::duration<double>(b.engage).count();
  servo_.motor().set_brake_torque(open ? 0.0 : b.torque_nm);
}

void VirtualDrive::step_homing(std::uint16_t cw) {
  const bool bit4 = (cw & controlword::kHomingOperationStart) != 0;
  const bool halt = (cw & controlword::kHalt) != 0;
  if (bit4 && !prev_home_bit4_ && !halt) {
    const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
    Homing::Parameters p;
    p.method = static_cast<int>(od_.get_int(dod::kHomingMethod, 0));
    p.speed_search_rad_s = static_cast<double>(od_.get_int(dod::kHomingSpeeds, 1)) / inc_per_rad;
    p.speed_zero_rad_s = static_cast<double>(od_.get_int(dod::kHomingSpeeds, 2)) / inc_per_rad;
    p.acceleration_rad_s2 = static_cast<double>(od_.get_int(dod::kHomingAcceleration, 0)) / inc_per_rad;
    homing_.start(p, motor().position_rad(), motor().velocity_rad_s());
    homing_moving_ = true;
  } else if (!bit4 || halt) {
    homing_.interrupt();
  }
  prev_home_bit4_ = bit4;
}

void VirtualDrive::servo_steps(int steps, double dt, TimePoint end) {
  const auto step_at = [&](int s) {  // the end of step s
    return end - std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                     std::chrono::duration<double>((steps - 1 - s) * dt));
  };
  const bool homing = state_ == State::kOperationEnabled && active_mode_ == drives::Mode::kHoming;
  for (int s = 0; s < steps; ++s) {
    if (homing && homing_moving_) {
      servo_.set_velocity_target(homing_.step(motor().position_rad(), dt));
      if (homing_.homes() != homes_applied_ && homing_.home_rad()) {
        // CiA 402: the zero is the home position plus the home offset (0x607C).
        const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
        homes_applied_ = homing_.homes();
        origin_rad_ = *homing_.home_rad() + static_cast<double>(od_.get_int(dod::kHomeOffset, 0)) / inc_per_rad;
      }
      if (!homing_.active()) {
        homing_moving_ = false;
        servo_.hold();
      }
    }
    update_brake(dt);
    if (state_ == State::kQuickStopActive && master_lost_) {
      // A quick stop with nobody sending SYNC: the drive ramps down on its own clock, and once
      // stopped does what 0x605A says (1-4: disable, 5-8: stay in Quick Stop Active, holding).
      const double a = static_cast<double>(od_.get_int(dod::kQuickStopDeceleration, 0)) * 2.0 * std::numbers::pi /
                       config_.increments_per_revolution;
      quick_stop_velocity_ -= std::clamp(quick_stop_velocity_, -a * dt, a * dt);
      servo_.set_velocity_target(quick_stop_velocity_);
      const auto option = od_.get_int(dod::kQuickStopOptionCode, 0);
      if (quick_stop_velocity_ == 0.0 && std::abs(motor().velocity_rad_s()) < 1e-3 && option >= 1 && option <= 4) {
        state_ = State::kSwitchOnDisabled;
        was_enabled_ = false;
        power_off();
      }
    }
    const double before_j = motor().energy().electrical_j;
    servo_.step(dt);
    if (config_.dc_link) config_.dc_link->add(link_member_, step_at(s), motor().energy().electrical_j - before_j);
    current_sum_ += motor().current_a();
    ++current_steps_;
  }
}

void VirtualDrive::advance_to(TimePoint now) {
  if (!physics_started_) {
    physics_at_ = now;
    physics_started_ = true;
    return;
  }
  const double dt = 1.0 / config_.servo_rate_hz;
  const double behind = std::chrono::duration<double>(now - physics_at_).count();
  if (!(behind >= dt)) return;
  // At most one second per call: a drive process that was stopped for longer does not replay it.
  const int steps = static_cast<int>(std::min(std::floor(behind / dt), config_.servo_rate_hz));
  servo_steps(steps, dt,
              physics_at_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                std::chrono::duration<double>(steps * dt)));
  physics_at_ = behind > 1.0 ? now
                             : physics_at_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                 std::chrono::duration<double>(steps * dt));
}

VirtualDrive::Consumer VirtualDrive::heartbeat_consumer() const noexcept {
  // 0x1016:1, read each time: a reset restores it without a write.
  const auto v = static_cast<std::uint32_t>(od_.get_int(canopen::od::kConsumerHeartbeatTime, 1));
  return {(v >> 16) & 0xFF, std::chrono::milliseconds{v & 0xFFFF}};
}

void VirtualDrive::supervise(TimePoint now) {
  const auto timeout = heartbeat_consumer().timeout;
  if (!master_armed_ || master_lost_ || timeout.count() == 0 || now - master_heard_ <= timeout) return;
  master_lost_ = true;
  emcy_.raise(0x8130, error_register::kCommunication, now);  // heartbeat error
  if (state_ != State::kOperationEnabled) return;
  switch (od_.get_int(dod::kAbortConnectionOptionCode, 0)) {
    case 1:
      raise_fault(0x8130, now);
      state_ = State::kFault;
      power_off();
      break;
    case 2:
      state_ = State::kSwitchOnDisabled;
      power_off();
      break;
    case 3:
      state_ = State::kQuickStopActive;
      quick_stop_velocity_ = motor().velocity_rad_s();  // the ramp starts where the motor is
      break;
    default: break;
  }
}

void VirtualDrive::resumed_after_stall(TimePoint since, TimePoint now) noexcept {
  if (master_armed_ && !master_lost_ && master_heard_ <= since) master_heard_ = now;
}

void VirtualDrive::poll(TimePoint now) {
  sdo_bus_.now = now;
  sdo_bus_.flush(now);
  if (sdo_bus_.silent) return;
  if (config_.real_time) advance_to(now);
  supervise(now);
  sdo_.poll(now);
  nmt_.poll(now);
  emcy_.poll(now);
  pdo_.poll(now, nmt_.state() == NmtState::kOperational);
}

std::string VirtualDrive::energy_report() const {
  const MotorEnergy& e = motor().energy();
  const nlohmann::json report = {{"node", config_.node},
                                 {"copper_j", e.copper_j},
                                 {"mechanical_j", e.mechanical_j},
                                 {"electrical_j", e.electrical_j},
                                 {"electrical_noregen_j", e.electrical_noregen_j},
                                 {"kinetic_j", motor().kinetic_j()},
                                 {"viscous_j", e.viscous_j},
                                 {"coulomb_j", e.coulomb_j},
                                 {"load_j", e.load_j},
                                 {"position_rad", motor().position_rad()}};
  return report.dump();
}

}  // namespace joule::vdrive
