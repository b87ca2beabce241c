// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/cia402.hpp"

namespace joule::drives {

std::string_view to_string(State state) noexcept {
  switch (state) {
    case State::kNotReadyToSwitchOn: return "Not ready to switch on";
    case State::kSwitchOnDisabled: return "Switch on disabled";
    case State::kReadyToSwitchOn: return "Ready to switch on";
    case State::kSwitchedOn: return "Switched on";
    case State::kOperationEnabled: return "Operation enabled";
    case State::kQuickStopActive: return "Quick stop active";
    case State::kFaultReactionActive: return "Fault reaction active";
    case State::kFault: return "Fault";
  }
  return "unknown";
}

State decode_state(std::uint16_t sw) noexcept {
  // Bits 0-3 ready to switch on, switched on, operation enabled, fault; 5 quick stop; 6 switch on disabled.
  switch (sw & 0x4F) {
    case 0x00: return State::kNotReadyToSwitchOn;
    case 0x40: return State::kSwitchOnDisabled;
    case 0x0F: return State::kFaultReactionActive;
    case 0x08: return State::kFault;
    default: break;
  }
  switch (sw & 0x6F) {
    case 0x21: return State::kReadyToSwitchOn;
    case 0x23: return State::kSwitchedOn;
    case 0x27: return State::kOperationEnabled;
    case 0x07: return State::kQuickStopActive;
    default: break;
  }
  // Patterns the standard leaves undefined (e.g. 0x0001 or 0x4008): the drive is not usable;
  // report the state whose bits it shows most, never an enabled one.
  if ((sw & 0x08) != 0) return State::kFault;
  if ((sw & 0x40) != 0) return State::kSwitchOnDisabled;
  return State::kNotReadyToSwitchOn;
}

std::optional<Command> command_towards_enabled(State state) noexcept {
  switch (state) {
    case State::kSwitchOnDisabled: return Command::kShutdown;         // transition 2
    case State::kReadyToSwitchOn: return Command::kSwitchOn;          // 3
    case State::kSwitchedOn: return Command::kEnableOperation;        // 4
    case State::kOperationEnabled: return Command::kEnableOperation;  // hold
    case State::kQuickStopActive: return Command::kDisableVoltage;    // 12, then from the start
    case State::kFault: return Command::kFaultReset;                  // 15
    case State::kNotReadyToSwitchOn:                                  // 1 happens by itself
    case State::kFaultReactionActive:                                 // 14 happens by itself
      return std::nullopt;
  }
  return std::nullopt;
}

Command command_towards_disabled(State state) noexcept {
  if (state == State::kOperationEnabled) return Command::kDisableOperation;  // 5: stop before voltage off
  return Command::kDisableVoltage;
}

std::string_view to_string(Mode mode) noexcept {
  switch (mode) {
    case Mode::kProfilePosition: return "profile position (pp)";
    case Mode::kVelocity: return "velocity (vl)";
    case Mode::kProfileVelocity: return "profile velocity (pv)";
    case Mode::kProfileTorque: return "profile torque (tq)";
    case Mode::kHoming: return "homing (hm)";
    case Mode::kInterpolatedPosition: return "interpolated position (ip)";
    case Mode::kCyclicSynchronousPosition: return "cyclic synchronous position (csp)";
    case Mode::kCyclicSynchronousVelocity: return "cyclic synchronous velocity (csv)";
    case Mode::kCyclicSynchronousTorque: return "cyclic synchronous torque (cst)";
  }
  return "unknown mode";
}

std::uint32_t supported_mode_bit(Mode mode) noexcept {
  // pp bit 0, vl 1, pv 2, tq 3, (4 reserved), hm 5, ip 6, csp 7, csv 8, cst 9: bit = mode − 1.
  return 1U << static_cast<unsigned>(static_cast<int>(mode) - 1);
}

HomingStatus decode_homing(std::uint16_t sw) noexcept {
  const bool reached = (sw & statusword::kTargetReached) != 0;
  if ((sw & statusword::kHomingError) != 0) return reached ? HomingStatus::kError : HomingStatus::kErrorMoving;
  if ((sw & statusword::kHomingAttained) != 0)
    return reached ? HomingStatus::kCompleted : HomingStatus::kAttainedMoving;
  return reached ? HomingStatus::kInterrupted : HomingStatus::kInProgress;
}

std::string_view to_string(HomingStatus s) noexcept {
  switch (s) {
    case HomingStatus::kInProgress: return "homing in progress";
    case HomingStatus::kInterrupted: return "homing interrupted or not started";
    case HomingStatus::kAttainedMoving: return "homing attained, not yet at rest";
    case HomingStatus::kCompleted: return "homing completed";
    case HomingStatus::kErrorMoving: return "homing error, still moving";
    case HomingStatus::kError: return "homing error";
  }
  return "?";
}

}  // namespace joule::drives
