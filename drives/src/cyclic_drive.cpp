// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/cyclic_drive.hpp"

#include "joule/canopen/little_endian.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string_view>

namespace joule::drives {

using namespace joule::canopen;

namespace {

std::int32_t le32(const Frame& f, std::size_t at) noexcept {
  return static_cast<std::int32_t>(load_le32(f.payload().subspan(at)));
}

}  // namespace

CyclicDrive::CyclicDrive(NodeId node, StreamMode mode, const DriveUnits& units, CurrentFeedback current,
                         const PdoLayout& layout, const EnablerConfig& enabler) noexcept
    : node_(node),
      mode_(mode),
      units_(units),
      current_(current),
      layout_(layout),
      enabler_config_(enabler),
      enabler_(enabler) {}

std::string_view to_string(FeedbackFault fault) noexcept {
  switch (fault) {
    case FeedbackFault::kNone: return "none";
    case FeedbackFault::kLength: return "a TPDO of the wrong length";
    case FeedbackFault::kStatusword: return "a statusword CiA 402 does not define";
    case FeedbackFault::kPositionJump: return "a position jump faster than the axis can move";
    case FeedbackFault::kUnconfirmedState: return "a state from one frame that the next samples contradicted";
    case FeedbackFault::kExtraTpdo: return "more TPDOs than SYNCs";
    case FeedbackFault::kPoweredAfterBoot: return "Operation Enabled after a boot-up before jouled enabled the drive";
    case FeedbackFault::kUnpaired: return "a second TPDO without the first of its SYNC";
    case FeedbackFault::kVelocity: return "a velocity faster than the axis can move";
    case FeedbackFault::kBeforeStart: return "a TPDO after a boot-up before jouled started the node";
  }
  return "?";
}

namespace {
bool defined_statusword(std::uint16_t sw) noexcept {
  switch (sw & 0x4F) {
    case 0x00:
    case 0x40:
    case 0x0F:
    case 0x08: return true;
    default: break;
  }
  switch (sw & 0x6F) {
    case 0x21:
    case 0x23:
    case 0x27:
    case 0x07: return true;
    default: return false;
  }
}
}  // namespace

void CyclicDrive::reset() noexcept {
  streaming_ = false;
  feedback_.statusword = 0;
  feedback_.state = State::kNotReadyToSwitchOn;
  feedback_.fresh_tpdos = 0;
  have_position_ = false;
  capture_hold_ = true;
  want_enabled_ = false;
  reaction_ = Reaction::kNone;
  lost_ = false;
  enable_sent_ = false;
  awaiting_start_ = true;
  pair_ = Pair::kNone;
  extra_score_ = 0;
  homing_ = homing_start_ = false;  // a booted drive is in its power-on mode
  trust_.set_homing(false);
  trust_.reset(true);  // it counts from a new origin
  setpoint_.cancel();
  halt_ = false;
  enabler_ = Enabler(enabler_config_);
}

// Two sources answer as this node: what was trusted may have been either, so nothing is until
// they have been quiet for a while, and then only where the drive can have got to.
void CyclicDrive::second_source() noexcept {
  ++feedback_.second_source;
  quiet_ = 0;
  trust_.reset(false);
}

bool CyclicDrive::reject(FeedbackFault why) noexcept {
  ++feedback_.rejected;
  feedback_.last_fault = why;
  return true;
}

void CyclicDrive::on_sync() noexcept {
  sync_credit_ = std::min(sync_credit_ + 1, max_credit());
  pair_ = Pair::kNone;
  trust_.period();
  if (quiet_ < kQuietPeriods) ++quiet_;
  if (extra_score_ > 0) --extra_score_;
  // A drive that has not given a trusted sample for the timeout: its feedback is lost, and
  // what comes next must confirm itself. One that applies torque is quick-stopped at once.
  if (!lost_ && timeout_periods_ > 0 && feedback_.fresh_tpdos > 0 && trust_.age_periods() > timeout_periods_) {
    lost_ = true;
    lost_age_ = trust_.age_periods();
    ++feedback_.losses;
    trust_.reset(false);
    const bool powered = feedback_.state == State::kOperationEnabled || feedback_.state == State::kQuickStopActive;
    if (powered || want_enabled_) quick_stop();
  }
}

double CyclicDrive::agreed_step() const noexcept {
  if (!trust_.has_step() || !trust_.has_previous_step()) return 0.0;
  const double a = trust_.last_step(), b = trust_.previous_step();
  if (a * b <= 0.0) return 0.0;
  return std::abs(a) < std::abs(b) ? a : b;  // the smaller of the two: both show at least this
}

void CyclicDrive::apply(const Frame& f, std::uint16_t sw, State state, std::int32_t position, TimePoint now) noexcept {
  feedback_.statusword = sw;
  feedback_.state = state;
  feedback_.position_increments = position;
  feedback_.current_per_mille = current_ == CurrentFeedback::kNone ? 0 : static_cast<std::int16_t>(f[6] | f[7] << 8);
  feedback_.position_rad = units_.position_from_drive(feedback_.position_increments);
  feedback_.current_a = std::numeric_limits<double>::quiet_NaN();
  feedback_.torque_nm = std::numeric_limits<double>::quiet_NaN();
  if (current_ == CurrentFeedback::kCurrent) {
    feedback_.current_a = units_.current_from_drive(feedback_.current_per_mille);
  } else if (current_ == CurrentFeedback::kTorque) {
    feedback_.torque_nm = units_.torque_from_drive(feedback_.current_per_mille);
  }
  have_position_ = true;
  // While the drive does not follow the setpoint, the hold is where it is (a trusted sample),
  // so that enabling it does not make it jump; while it follows, the last target sent. During a
  // quick stop nothing received becomes the hold: the drive brakes by itself.
  // A PP drive's target is where its generator ends, not where it is: its hold is always a sample.
  if ((capture_hold_ || !streaming_ || mode_ == StreamMode::kPp) && reaction_ == Reaction::kNone) {
    hold_ = position;
    capture_hold_ = false;
  }
  // Without a velocity TPDO: the change over the last period of consecutive samples.
  if (layout_.velocity_tpdo == 0) {
    const double step = trust_.has_step() ? static_cast<double>(trust_.last_step()) : 0.0;
    feedback_.velocity_rad_s = period_s_ > 0.0 ? step / units_.increments_per_rad() / period_s_ : 0.0;
  }
  lost_ = false;
  ++feedback_.tpdos;
  ++feedback_.fresh_tpdos;
  feedback_.stamp = now;
}

bool CyclicDrive::on_frame(const Frame& f, TimePoint now) noexcept {
  if (f.kind() != FrameKind::kData || f.extended()) return false;
  const bool tpdo1 = f.id() == cob::tpdo(layout_.tpdo, node_);
  const bool tpdo2 = layout_.velocity_tpdo != 0 && f.id() == cob::tpdo(layout_.velocity_tpdo, node_);
  if ((tpdo1 || tpdo2) && awaiting_start_) {
    second_source();
    return reject(FeedbackFault::kBeforeStart);
  }
  if (tpdo1) {
    pair_ = Pair::kUntrusted;
    if (sync_credit_ == 0) {  // no SYNC asked for it
      extra_score_ += kExtraScore;
      if (extra_score_ >= kExtraThreshold) {
        extra_score_ = 0;
        second_source();
      }
      return reject(FeedbackFault::kExtraTpdo);
    }
    --sync_credit_;
    // statusword 2 + position 4 + current 2 (nothing for a drive without current and torque)
    if (f.dlc() != (current_ == CurrentFeedback::kNone ? 6 : 8)) return reject(FeedbackFault::kLength);
    const auto sw = static_cast<std::uint16_t>(f[0] | f[1] << 8);
    if (!defined_statusword(sw)) return reject(FeedbackFault::kStatusword);
    const State state = decode_state(sw);
    // A rebooted drive is not powered until jouled enables it: another node is.
    if (!enable_sent_ && (state == State::kOperationEnabled || state == State::kQuickStopActive)) {
      second_source();
      return reject(FeedbackFault::kPoweredAfterBoot);
    }
    if (!single_source()) {
      ++feedback_.pending;
      return true;
    }
    const FeedbackTrust::Counts before = trust_.counts();
    const Verdict v = trust_.take(Sample{state, sw, le32(f, 2)});
    const FeedbackTrust::Counts& after = trust_.counts();
    feedback_.enabled_jumps = after.enabled_jumps;
    feedback_.garbage_states = after.garbage_states;
    feedback_.position_jumps = after.new_origins;
    if (after.alternations != before.alternations) second_source();
    if (after.garbage_states != before.garbage_states) {
      ++feedback_.rejected;
      feedback_.last_fault = FeedbackFault::kUnconfirmedState;
    }
    if (v == Verdict::kRejected) return reject(FeedbackFault::kPositionJump);
    if (v == Verdict::kPending) {
      ++feedback_.pending;
      return true;
    }
    if (after.new_origins != before.new_origins) capture_hold_ = true;  // the hold is where the drive now is
    apply(f, sw, state, le32(f, 2), now);
    pair_ = Pair::kTrusted;
    return true;
  }
  if (tpdo2) {
    const Pair pair = pair_;
    pair_ = Pair::kNone;
    if (pair == Pair::kNone) return reject(FeedbackFault::kUnpaired);
    if (f.dlc() != (current_mean_ ? 8 : 4)) return reject(FeedbackFault::kLength);
    if (pair != Pair::kTrusted) return true;  // its first TPDO was not believed: neither is this one
    const std::int32_t v = le32(f, 0);
    if (max_velocity_units_ > 0.0 && std::abs(static_cast<double>(v)) > max_velocity_units_)
      return reject(FeedbackFault::kVelocity);
    feedback_.velocity_units = v;
    feedback_.velocity_rad_s = units_.velocity_from_drive(feedback_.velocity_units);
    if (current_mean_) {
      feedback_.current_mean_a = le32(f, 4) / 1000.0;  // mA
      feedback_.mean_tpdos = feedback_.tpdos;          // the mean of the period that TPDO 1 ended
    }
    return true;
  }
  return false;
}

std::uint16_t CyclicDrive::controlword(TimePoint now) noexcept {
  std::uint16_t cw = state_command(now);
  // Profile position: the new set-point's edge, only to an enabled drive that follows the target
  // this RPDO carries; a quick stop, a disable or a drive that left Operation Enabled drops it.
  if (mode_ == StreamMode::kPp) {
    if (feedback_.state == State::kOperationEnabled && !homing_ && !capture_hold_ && want_enabled_ &&
        reaction_ == Reaction::kNone && cw == static_cast<std::uint16_t>(Command::kEnableOperation)) {
      const std::uint16_t bits = setpoint_.step(feedback_.statusword);
      cw |= bits;
      if (bits != 0) {
        cw |= controlword::kChangeSetImmediately;
        halt_ = false;  // the new set-point takes the halt off in the same RPDO
      }
      if (halt_) cw |= controlword::kHalt;
    } else {
      setpoint_.cancel();
    }
  }
  return cw;
}

std::uint16_t CyclicDrive::state_command(TimePoint now) noexcept {
  const State s = feedback_.state;
  const bool fault = s == State::kFault || s == State::kFaultReactionActive;
  if (reaction_ == Reaction::kQuickStop) {
    // Whatever the feedback says (it may be lost): a drive in fault is already off.
    if (!quick_stop_supported_ || (fault && trusted())) return static_cast<std::uint16_t>(Command::kDisableVoltage);
    return static_cast<std::uint16_t>(Command::kQuickStop);
  }
  if (reaction_ == Reaction::kRested) {
    return static_cast<std::uint16_t>(want_enabled_ ? Command::kDisableOperation : command_towards_disabled(s));
  }
  // Nothing trusted to go by: Quick Stop, which leaves a disabled drive as it is and brakes one
  // that still runs (after a boot-up another node sent, say) instead of letting it coast.
  if (feedback_.fresh_tpdos == 0 || lost_)
    return static_cast<std::uint16_t>(quick_stop_supported_ ? Command::kQuickStop : Command::kDisableVoltage);
  if (!want_enabled_) return static_cast<std::uint16_t>(command_towards_disabled(s));
  std::uint16_t cw = enabler_.step(feedback_.statusword, now);
  // Enabling a turning motor (a falling load, a coasting wheel): into its motion, not onto the hold.
  if (cw == static_cast<std::uint16_t>(Command::kEnableOperation) && s != State::kOperationEnabled)
    coast_step_ = turning_step_ > 0.0 && std::abs(agreed_step()) > turning_step_ ? agreed_step() : 0.0;
  if (homing_start_ && s == State::kOperationEnabled) cw |= controlword::kHomingOperationStart;
  return cw;
}

CycleResult CyclicDrive::make_rpdo(double setpoint, bool follow, TimePoint now, Frame& out) noexcept {
  CycleResult result = feedback_.fresh_tpdos == 0 ? CycleResult::kNoFeedback : CycleResult::kOk;
  const std::uint16_t controlword = this->controlword(now);
  if (controlword == static_cast<std::uint16_t>(Command::kEnableOperation)) enable_sent_ = true;
  std::int32_t target = 0;
  // Only an enabled drive that is wanted enabled, and whose feedback is trusted, follows the
  // setpoint; otherwise a CSP target is the hold position (captured from a trusted sample after
  // enable, else the last target sent), so that nothing jumps when the drive is (re-)enabled or
  // stopping, and nothing received is sent back as a target.
  const bool streaming = follow && want_enabled_ && reaction_ == Reaction::kNone && !homing_ && !lost_ &&
                         feedback_.state == State::kOperationEnabled && !capture_hold_;
  if (!streaming && (!want_enabled_ || reaction_ != Reaction::kNone)) coast_step_ = 0.0;
  if (!streaming || result == CycleResult::kNoFeedback) {
    target = targets_position(mode_) ? hold_ : 0;
    if (coast_step_ != 0.0 && result != CycleResult::kNoFeedback) {
      // Where the motor is by the time the drive acts (its sample is a period or two old), and on.
      constexpr double kLeadPeriods = 2.0;
      const double step = coast_step_ * (static_cast<double>(trust_.age_periods()) + kLeadPeriods);
      if (targets_position(mode_)) {
        target = static_cast<std::int32_t>(static_cast<std::uint32_t>(feedback_.position_increments) +
                                           static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(step))));
        hold_ = target;
      } else if (period_s_ > 0.0) {
        target = static_cast<std::int32_t>(std::lround(coast_step_ / period_s_ * units_.velocity_factor));
      }
    }
    if (result == CycleResult::kOk) result = CycleResult::kNotEnabled;
  } else {
    const bool ok = targets_position(mode_) ? units_.position_to_drive(setpoint, target)
                                            : units_.velocity_to_drive(setpoint, target);
    if (!ok) {
      target = last_target_;
      result = CycleResult::kSetpointOutOfRange;
    }
  }
  last_target_ = target;
  if (streaming && !streaming_) coast_step_ = 0.0;             // read by the master this cycle, then done
  if (streaming && mode_ == StreamMode::kCsp) hold_ = target;  // a later hold keeps the last target
  streaming_ = streaming;
  const auto t = static_cast<std::uint32_t>(target);
  const std::array<std::uint8_t, 6> bytes{
      static_cast<std::uint8_t>(controlword), static_cast<std::uint8_t>(controlword >> 8),
      static_cast<std::uint8_t>(t),           static_cast<std::uint8_t>(t >> 8),
      static_cast<std::uint8_t>(t >> 16),     static_cast<std::uint8_t>(t >> 24)};
  std::error_code ec;
  // A fixed RPDO of the controlword alone (the target went by SDO).
  const std::size_t length = layout_.rpdo_target ? bytes.size() : 2;
  out = Frame::data(cob::rpdo(layout_.rpdo, node_), std::span(bytes.data(), length), IdFormat::kStandard, ec);
  return result;
}

void NewSetpointHandshake::request() noexcept {
  if (phase_ == Phase::kIdle) {
    phase_ = Phase::kRaised;
    raised_cycles_ = 0;
  } else {
    // Bit 4 is still high for the last set-point (the drive took that one on its edge), or its
    // acknowledgement has not cleared: this one gets an edge of its own once it has.
    again_ = true;
  }
}

std::uint16_t NewSetpointHandshake::step(std::uint16_t statusword) noexcept {
  const bool ack = (statusword & statusword::kSetpointAcknowledge) != 0;
  switch (phase_) {
    case Phase::kIdle: return 0;
    case Phase::kRaised:
      if (!ack) {
        if (raised_cycles_ < UINT32_MAX) ++raised_cycles_;
        return controlword::kNewSetpoint;
      }
      phase_ = Phase::kLowered;
      ++acknowledged_;
      return 0;
    case Phase::kLowered:
      if (ack) return 0;
      phase_ = again_ ? Phase::kRaised : Phase::kIdle;
      raised_cycles_ = 0;
      again_ = false;
      return phase_ == Phase::kRaised ? controlword::kNewSetpoint : 0;
  }
  return 0;
}

}  // namespace joule::drives
