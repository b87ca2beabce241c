// SPDX-License-Identifier: Apache-2.0
#pragma once
// CiA 402 (IEC 61800-7-201) names in one place, and the drive state machine as pure functions:
// statusword 0x6041 decoded to its eight states, controlword 0x6040 commands, and the command
// that moves a drive one transition closer to Operation Enabled.

#include <cstdint>
#include <optional>
#include <string_view>

namespace joule::drives {

namespace od {
inline constexpr std::uint16_t kAbortConnectionOptionCode = 0x6007;
inline constexpr std::uint16_t kErrorCode = 0x603F;
inline constexpr std::uint16_t kControlword = 0x6040;
inline constexpr std::uint16_t kStatusword = 0x6041;
inline constexpr std::uint16_t kQuickStopOptionCode = 0x605A;
inline constexpr std::uint16_t kModesOfOperation = 0x6060;
inline constexpr std::uint16_t kModesOfOperationDisplay = 0x6061;
inline constexpr std::uint16_t kPositionActualValue = 0x6064;
inline constexpr std::uint16_t kFollowingErrorWindow = 0x6065;
inline constexpr std::uint16_t kFollowingErrorTimeOut = 0x6066;
inline constexpr std::uint16_t kVelocityActualValue = 0x606C;
inline constexpr std::uint16_t kTargetTorque = 0x6071;
inline constexpr std::uint16_t kMaxCurrent = 0x6073;
inline constexpr std::uint16_t kMotorRatedCurrent = 0x6075;
inline constexpr std::uint16_t kMotorRatedTorque = 0x6076;
inline constexpr std::uint16_t kTorqueActualValue = 0x6077;
inline constexpr std::uint16_t kCurrentActualValue = 0x6078;
inline constexpr std::uint16_t kDcLinkCircuitVoltage = 0x6079;
inline constexpr std::uint16_t kTargetPosition = 0x607A;
inline constexpr std::uint16_t kHomeOffset = 0x607C;
inline constexpr std::uint16_t kSoftwarePositionLimit = 0x607D;
inline constexpr std::uint16_t kMaxMotorSpeed = 0x6080;
inline constexpr std::uint16_t kProfileVelocity = 0x6081;
inline constexpr std::uint16_t kProfileAcceleration = 0x6083;
inline constexpr std::uint16_t kProfileDeceleration = 0x6084;
inline constexpr std::uint16_t kQuickStopDeceleration = 0x6085;
inline constexpr std::uint16_t kMotionProfileType = 0x6086;  // see motion_profile_type
inline constexpr std::uint16_t kPositionEncoderResolution = 0x608F;
inline constexpr std::uint16_t kGearRatio = 0x6091;
inline constexpr std::uint16_t kHomingMethod = 0x6098;
inline constexpr std::uint16_t kHomingSpeeds = 0x6099;  // :01 during search for switch, :02 during search for zero
inline constexpr std::uint16_t kHomingAcceleration = 0x609A;
inline constexpr std::uint16_t kProfileJerk = 0x60A4;  // :01..:06 profile jerk 1..6, increments/s³
inline constexpr std::uint16_t kInterpolationTimePeriod = 0x60C2;
inline constexpr std::uint16_t kDigitalInputs = 0x60FD;   // bit 0 negative limit, 1 positive limit, 2 home switch
inline constexpr std::uint16_t kDigitalOutputs = 0x60FE;  // :01 physical outputs (bit 0 set brake), :02 bit mask
inline constexpr std::uint32_t kSetBrake = 0x00000001;    // 0x60FE:01 and :02 bit 0
inline constexpr std::uint16_t kTargetVelocity = 0x60FF;
inline constexpr std::uint16_t kSupportedDriveModes = 0x6502;
}  // namespace od

// 0x6086 motion profile type: how the drive's profile generator ramps (CiA 402).
namespace motion_profile_type {
inline constexpr std::int16_t kLinearRamp = 0;       // the trapezoid
inline constexpr std::int16_t kJerkLimitedRamp = 3;  // the S-curve, at the profile jerk 0x60A4
}  // namespace motion_profile_type

enum class State : std::uint8_t {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
};
std::string_view to_string(State state) noexcept;

// Statusword bits beyond the state (CiA 402, 6.2.2).
namespace statusword {
inline constexpr std::uint16_t kVoltageEnabled = 1U << 4;
inline constexpr std::uint16_t kWarning = 1U << 7;
inline constexpr std::uint16_t kRemote = 1U << 9;
inline constexpr std::uint16_t kTargetReached = 1U << 10;
inline constexpr std::uint16_t kInternalLimitActive = 1U << 11;
inline constexpr std::uint16_t kSetpointAcknowledge = 1U << 12;  // PP; "target ignored" in CSP/CSV
inline constexpr std::uint16_t kFollowingError = 1U << 13;       // PP and CSP
inline constexpr std::uint16_t kHomingAttained = 1U << 12;       // homing mode
inline constexpr std::uint16_t kHomingError = 1U << 13;          // homing mode
}  // namespace statusword

// What a drive in homing mode says with bits 10, 12 and 13 (CiA 402-2, homing mode).
enum class HomingStatus : std::uint8_t {
  kInProgress,      // 0 0 0
  kInterrupted,     // bit 10: interrupted or not started
  kAttainedMoving,  // bit 12: home found, not yet at rest
  kCompleted,       // bits 10 and 12
  kErrorMoving,     // bit 13
  kError,           // bits 10 and 13
};
HomingStatus decode_homing(std::uint16_t statusword) noexcept;
std::string_view to_string(HomingStatus status) noexcept;

// Every statusword decodes to one of the eight states; the table is the standard's.
State decode_state(std::uint16_t statusword) noexcept;

// Controlword commands (bits 0-3 and 7). Mode-specific bits 4-6 and halt (bit 8) are separate.
enum class Command : std::uint16_t {
  kShutdown = 0x0006,
  kSwitchOn = 0x0007,
  kSwitchOnAndEnable = 0x000F,
  kDisableVoltage = 0x0000,
  kQuickStop = 0x0002,
  kDisableOperation = 0x0007,
  kEnableOperation = 0x000F,
  kFaultReset = 0x0080,  // acts on the rising edge of bit 7
};
namespace controlword {
inline constexpr std::uint16_t kNewSetpoint = 1U << 4;           // PP
inline constexpr std::uint16_t kChangeSetImmediately = 1U << 5;  // PP
inline constexpr std::uint16_t kRelative = 1U << 6;              // PP
inline constexpr std::uint16_t kHomingOperationStart = 1U << 4;  // homing mode: starts on the rising edge
inline constexpr std::uint16_t kHalt = 1U << 8;
}  // namespace controlword

// The controlword that takes a drive in `state` one transition towards Operation Enabled.
// Nothing when the drive must be left alone (it is moving by itself: Not ready to switch on,
// Fault reaction active). For Fault it is the fault reset; the caller produces the rising edge
// (0x0000 for a cycle before 0x0080).
std::optional<Command> command_towards_enabled(State state) noexcept;

// The controlword that takes a drive towards Switch on disabled (voltage off).
Command command_towards_disabled(State state) noexcept;

// Modes of operation (0x6060 / 0x6061) and the bits of supported drive modes (0x6502).
enum class Mode : std::int8_t {
  kProfilePosition = 1,
  kVelocity = 2,
  kProfileVelocity = 3,
  kProfileTorque = 4,
  kHoming = 6,
  kInterpolatedPosition = 7,
  kCyclicSynchronousPosition = 8,
  kCyclicSynchronousVelocity = 9,
  kCyclicSynchronousTorque = 10,
};
std::string_view to_string(Mode mode) noexcept;
// Bit of `mode` in 0x6502: pp bit 0, vl 1, pv 2, tq 3, hm 5, ip 6, csp 7, csv 8, cst 9.
std::uint32_t supported_mode_bit(Mode mode) noexcept;

}  // namespace joule::drives
