#include "joule/drives/cyclic_drive.hpp"

#include "joule/canopen/little_endian.hpp"

#include <array>
#include <cmath>
#include <limits>

namespace joule::drives {

using namespace joule::canopen;

namespace {

std::int32_t le32(const Frame& f, std::size_t at) noexcept {
  return static_cast<std::int32_t>(load_le32(f.payload().subspan(at)));
}

}  // namespace

CyclicDrive::CyclicDrive(NodeId node, StreamMode mode, const DriveUnits& units, bool current_actual, unsigned pdo,
                         const EnablerConfig& enabler) noexcept
    : node_(node), mode_(mode), units_(units), current_actual_(current_actual), pdo_(pdo), enabler_(enabler) {}

bool CyclicDrive::on_frame(const Frame& f, TimePoint now) noexcept {
  if (f.kind() != FrameKind::kData || f.extended()) return false;
  if (f.id() == cob::tpdo(pdo_, node_)) {
    if (f.dlc() < 8) return true;  // statusword 2 + position 4 + current 2
    feedback_.statusword = static_cast<std::uint16_t>(f[0] | f[1] << 8);
    feedback_.state = decode_state(feedback_.statusword);
    feedback_.position_increments = le32(f, 2);
    feedback_.current_per_mille = static_cast<std::int16_t>(f[6] | f[7] << 8);
    feedback_.position_rad = units_.position_from_drive(feedback_.position_increments);
    if (current_actual_) {
      feedback_.current_a = units_.current_from_drive(feedback_.current_per_mille);
    } else {
      feedback_.current_a = std::numeric_limits<double>::quiet_NaN();
      feedback_.torque_nm = units_.torque_from_drive(feedback_.current_per_mille);
    }
    ++feedback_.tpdos;
    feedback_.stamp = now;
    return true;
  }
  if (f.id() == cob::tpdo(pdo_ + 1, node_)) {
    if (f.dlc() < 4) return true;
    feedback_.velocity_units = le32(f, 0);
    feedback_.velocity_rad_s = units_.velocity_from_drive(feedback_.velocity_units);
    if (current_mean_ && f.dlc() >= 8) {
      feedback_.current_mean_a = le32(f, 4) / 1000.0;  // mA
      feedback_.mean_tpdos = feedback_.tpdos;  // the mean of the period that TPDO 1 ended
    }
    return true;
  }
  return false;
}

CycleResult CyclicDrive::make_rpdo(double setpoint, TimePoint now, Frame& out) noexcept {
  CycleResult result = CycleResult::kOk;
  std::uint16_t controlword = static_cast<std::uint16_t>(Command::kDisableVoltage);
  if (feedback_.tpdos == 0) {
    result = CycleResult::kNoFeedback;
  } else if (quick_stop_ && feedback_.state == State::kOperationEnabled) {
    controlword = static_cast<std::uint16_t>(Command::kQuickStop);
  } else if (want_enabled_) {
    controlword = enabler_.step(feedback_.statusword, now);
  } else {
    controlword = static_cast<std::uint16_t>(command_towards_disabled(feedback_.state));
  }
  std::int32_t target = 0;
  // Only an enabled drive that is wanted enabled follows the setpoint; otherwise a CSP target
  // holds the actual position, so that nothing jumps when the drive is (re-)enabled or stopping.
  const bool streaming = want_enabled_ && !quick_stop_ && feedback_.state == State::kOperationEnabled;
  if (!streaming || result == CycleResult::kNoFeedback) {
    target = mode_ == StreamMode::kCsp ? feedback_.position_increments : 0;
    if (result == CycleResult::kOk) result = CycleResult::kNotEnabled;
  } else {
    const bool ok = mode_ == StreamMode::kCsp ? units_.position_to_drive(setpoint, target) : units_.velocity_to_drive(setpoint, target);
    if (!ok) {
      target = last_target_;
      result = CycleResult::kSetpointOutOfRange;
    }
  }
  last_target_ = target;
  const auto t = static_cast<std::uint32_t>(target);
  const std::array<std::uint8_t, 6> bytes{static_cast<std::uint8_t>(controlword), static_cast<std::uint8_t>(controlword >> 8),
                                          static_cast<std::uint8_t>(t),           static_cast<std::uint8_t>(t >> 8),
                                          static_cast<std::uint8_t>(t >> 16),     static_cast<std::uint8_t>(t >> 24)};
  std::error_code ec;
  out = Frame::data(cob::rpdo(pdo_, node_), bytes, IdFormat::kStandard, ec);
  return result;
}

std::uint16_t NewSetpointHandshake::step(std::uint16_t statusword) noexcept {
  const bool ack = (statusword & statusword::kSetpointAcknowledge) != 0;
  switch (phase_) {
    case Phase::kIdle:
      return 0;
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
