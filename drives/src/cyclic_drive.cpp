#include "joule/drives/cyclic_drive.hpp"

#include "joule/canopen/little_endian.hpp"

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

CyclicDrive::CyclicDrive(NodeId node, StreamMode mode, const DriveUnits& units, CurrentFeedback current, unsigned pdo,
                         const EnablerConfig& enabler) noexcept
    : node_(node),
      mode_(mode),
      units_(units),
      current_(current),
      pdo_(pdo),
      enabler_config_(enabler),
      enabler_(enabler) {}

std::string_view to_string(FeedbackFault fault) noexcept {
  switch (fault) {
    case FeedbackFault::kNone: return "none";
    case FeedbackFault::kLength: return "a TPDO of the wrong length";
    case FeedbackFault::kStatusword: return "a statusword CiA 402 does not define";
    case FeedbackFault::kTransition: return "a state change CiA 402 does not have";
    case FeedbackFault::kPositionJump: return "a position jump faster than the axis can move";
  }
  return "?";
}

bool plausible_transition(State from, State to) noexcept {
  if (from == to || to == State::kFault || to == State::kFaultReactionActive) return true;
  auto rank = [](State s) {  // the enabling chain
    switch (s) {
      case State::kSwitchOnDisabled: return 1;
      case State::kReadyToSwitchOn: return 2;
      case State::kSwitchedOn: return 3;
      case State::kOperationEnabled: return 4;
      default: return 0;
    }
  };
  switch (from) {
    case State::kNotReadyToSwitchOn: return to == State::kSwitchOnDisabled;                                 // 1
    case State::kFault: return to == State::kSwitchOnDisabled;                                              // 15
    case State::kFaultReactionActive: return false;                                                         // only 14
    case State::kQuickStopActive: return to == State::kSwitchOnDisabled || to == State::kOperationEnabled;  // 12, 16
    case State::kOperationEnabled:
      if (to == State::kQuickStopActive) return true;  // 11
      [[fallthrough]];
    default: return rank(to) > 0 && rank(from) > 0;  // 2-10: forward along the chain or back down it
  }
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
  agreeing_jumps_ = 0;
  want_enabled_ = false;
  quick_stop_ = false;
  homing_ = homing_start_ = false;  // a booted drive is in its power-on mode
  enabler_ = Enabler(enabler_config_);
}

bool CyclicDrive::on_frame(const Frame& f, TimePoint now) noexcept {
  if (f.kind() != FrameKind::kData || f.extended()) return false;
  auto reject = [this](FeedbackFault why) {
    ++feedback_.rejected;
    feedback_.last_fault = why;
    return true;
  };
  if (f.id() == cob::tpdo(pdo_, node_)) {
    // statusword 2 + position 4 + current 2 (nothing for a drive without current and torque)
    if (f.dlc() != (current_ == CurrentFeedback::kNone ? 6 : 8)) return reject(FeedbackFault::kLength);
    const auto sw = static_cast<std::uint16_t>(f[0] | f[1] << 8);
    if (!defined_statusword(sw)) return reject(FeedbackFault::kStatusword);
    const State state = decode_state(sw);
    const bool first = feedback_.fresh_tpdos == 0;
    if (!first && !plausible_transition(feedback_.state, state)) return reject(FeedbackFault::kTransition);
    const std::int32_t position = le32(f, 2);
    if (have_position_ && max_step_ > 0.0) {
      const auto step = static_cast<double>(static_cast<std::int32_t>(
          static_cast<std::uint32_t>(position) - static_cast<std::uint32_t>(feedback_.position_increments)));
      const double allowed = max_step_ * (1.0 + cycles_since_sample_);
      if (std::abs(step) > allowed) {
        // A drive that truly jumped shows the new position again and again, each next to the
        // last; garbage does not. In homing mode a jump is the origin the homing set.
        const auto from_jump = static_cast<double>(static_cast<std::int32_t>(
            static_cast<std::uint32_t>(position) - static_cast<std::uint32_t>(jump_position_)));
        agreeing_jumps_ = agreeing_jumps_ > 0 && std::abs(from_jump) <= 2.0 * max_step_ ? agreeing_jumps_ + 1 : 1;
        jump_position_ = position;
        if (agreeing_jumps_ < 3 && !homing_) return reject(FeedbackFault::kPositionJump);
        ++feedback_.position_jumps;
        capture_hold_ = true;  // the hold position is where the drive now is
      }
    }
    agreeing_jumps_ = 0;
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
    // While the drive does not follow the setpoint, the hold is where it is (a checked sample),
    // so that enabling it does not make it jump; while it follows, the last target sent.
    if (capture_hold_ || !streaming_) {
      hold_ = position;
      capture_hold_ = false;
    }
    cycles_since_sample_ = 0;
    ++feedback_.tpdos;
    ++feedback_.fresh_tpdos;
    feedback_.stamp = now;
    return true;
  }
  if (f.id() == cob::tpdo(pdo_ + 1, node_)) {
    if (f.dlc() != (current_mean_ ? 8 : 4)) return reject(FeedbackFault::kLength);
    feedback_.velocity_units = le32(f, 0);
    feedback_.velocity_rad_s = units_.velocity_from_drive(feedback_.velocity_units);
    if (current_mean_) {
      feedback_.current_mean_a = le32(f, 4) / 1000.0;  // mA
      feedback_.mean_tpdos = feedback_.tpdos;          // the mean of the period that TPDO 1 ended
    }
    return true;
  }
  return false;
}

CycleResult CyclicDrive::make_rpdo(double setpoint, TimePoint now, Frame& out) noexcept {
  CycleResult result = CycleResult::kOk;
  std::uint16_t controlword = static_cast<std::uint16_t>(Command::kDisableVoltage);
  if (feedback_.fresh_tpdos == 0) {
    result = CycleResult::kNoFeedback;
  } else if (quick_stop_ && feedback_.state == State::kOperationEnabled) {
    controlword = static_cast<std::uint16_t>(Command::kQuickStop);
  } else if (want_enabled_) {
    controlword = enabler_.step(feedback_.statusword, now);
    if (homing_start_ && feedback_.state == State::kOperationEnabled) controlword |= controlword::kHomingOperationStart;
  } else {
    controlword = static_cast<std::uint16_t>(command_towards_disabled(feedback_.state));
  }
  std::int32_t target = 0;
  ++cycles_since_sample_;
  // Only an enabled drive that is wanted enabled follows the setpoint; otherwise a CSP target
  // is the hold position (captured from the first checked sample after enable, else the last
  // target sent), so that nothing jumps when the drive is (re-)enabled or stopping, and nothing
  // received is sent back as a target.
  const bool streaming =
      want_enabled_ && !quick_stop_ && !homing_ && feedback_.state == State::kOperationEnabled && !capture_hold_;
  if (!streaming || result == CycleResult::kNoFeedback) {
    target = mode_ == StreamMode::kCsp ? hold_ : 0;
    if (result == CycleResult::kOk) result = CycleResult::kNotEnabled;
  } else {
    const bool ok = mode_ == StreamMode::kCsp ? units_.position_to_drive(setpoint, target)
                                              : units_.velocity_to_drive(setpoint, target);
    if (!ok) {
      target = last_target_;
      result = CycleResult::kSetpointOutOfRange;
    }
  }
  last_target_ = target;
  if (streaming && mode_ == StreamMode::kCsp) hold_ = target;  // a later hold keeps the last target
  streaming_ = streaming;
  const auto t = static_cast<std::uint32_t>(target);
  const std::array<std::uint8_t, 6> bytes{
      static_cast<std::uint8_t>(controlword), static_cast<std::uint8_t>(controlword >> 8),
      static_cast<std::uint8_t>(t),           static_cast<std::uint8_t>(t >> 8),
      static_cast<std::uint8_t>(t >> 16),     static_cast<std::uint8_t>(t >> 24)};
  std::error_code ec;
  out = Frame::data(cob::rpdo(pdo_, node_), bytes, IdFormat::kStandard, ec);
  return result;
}

std::uint16_t NewSetpointHandshake::step(std::uint16_t statusword) noexcept {
  const bool ack = (statusword & statusword::kSetpointAcknowledge) != 0;
  switch (phase_) {
    case Phase::kIdle: return 0;
    case Phase::kRaised:
      if (!ack) return controlword::kNewSetpoint;
      phase_ = Phase::kLowered;
      return 0;
    case Phase::kLowered:
      if (!ack) phase_ = Phase::kIdle;
      return 0;
  }
  return 0;
}

}  // namespace joule::drives
