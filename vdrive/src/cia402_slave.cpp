// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/cia402_slave.hpp"

namespace joule::vdrive {
using namespace joule::drives;
namespace {

// Device control commands by their bit patterns (bits 0-3 and 7).
bool disable_voltage(std::uint16_t cw) noexcept { return (cw & 0x0002) == 0; }
bool quick_stop(std::uint16_t cw) noexcept { return (cw & 0x0006) == 0x0002; }
bool shutdown(std::uint16_t cw) noexcept { return (cw & 0x0007) == 0x0006; }
bool switch_on(std::uint16_t cw) noexcept { return (cw & 0x000F) == 0x0007; }
bool enable_operation(std::uint16_t cw) noexcept { return (cw & 0x000F) == 0x000F; }

}  // namespace

State slave_next_state(State s, std::uint16_t cw, const SlaveEvents& e) noexcept {
  if (e.fault && s != State::kFault && s != State::kFaultReactionActive) return State::kFaultReactionActive;  // 13
  switch (s) {
    case State::kNotReadyToSwitchOn: return State::kSwitchOnDisabled;                  // 1: initialisation done
    case State::kSwitchOnDisabled: return shutdown(cw) ? State::kReadyToSwitchOn : s;  // 2
    case State::kReadyToSwitchOn:
      if (disable_voltage(cw) || quick_stop(cw)) return State::kSwitchOnDisabled;  // 7
      if (switch_on(cw) || enable_operation(cw)) return State::kSwitchedOn;        // 3
      return s;
    case State::kSwitchedOn:
      if (disable_voltage(cw) || quick_stop(cw)) return State::kSwitchOnDisabled;  // 10
      if (shutdown(cw)) return State::kReadyToSwitchOn;                            // 6
      if (enable_operation(cw)) return State::kOperationEnabled;                   // 4
      return s;
    case State::kOperationEnabled:
      if (disable_voltage(cw)) return State::kSwitchOnDisabled;  // 9
      if (quick_stop(cw)) return State::kQuickStopActive;        // 11
      if (shutdown(cw)) return State::kReadyToSwitchOn;          // 8
      if (switch_on(cw)) return State::kSwitchedOn;              // 5
      return s;
    case State::kQuickStopActive:
      if (disable_voltage(cw)) return State::kSwitchOnDisabled;  // 12
      if (e.quick_stop_done && e.quick_stop_option >= 1 && e.quick_stop_option <= 4) return State::kSwitchOnDisabled;
      if (e.quick_stop_option >= 5 && e.quick_stop_option <= 8 && enable_operation(cw))
        return State::kOperationEnabled;  // 16
      return s;
    case State::kFaultReactionActive: return e.fault_reaction_done ? State::kFault : s;        // 14
    case State::kFault: return e.fault_reset_edge && !e.fault ? State::kSwitchOnDisabled : s;  // 15
  }
  return s;
}

std::uint16_t slave_statusword(State s, std::uint16_t other) noexcept {
  std::uint16_t bits = 0;
  switch (s) {
    case State::kNotReadyToSwitchOn: bits = 0x0000; break;
    case State::kSwitchOnDisabled: bits = 0x0040; break;
    case State::kReadyToSwitchOn: bits = 0x0021; break;
    case State::kSwitchedOn: bits = 0x0023 | statusword::kVoltageEnabled; break;
    case State::kOperationEnabled: bits = 0x0027 | statusword::kVoltageEnabled; break;
    case State::kQuickStopActive: bits = 0x0007 | statusword::kVoltageEnabled; break;
    case State::kFaultReactionActive: bits = 0x000F | statusword::kVoltageEnabled; break;
    case State::kFault: bits = 0x0008; break;
  }
  return static_cast<std::uint16_t>(bits | (other & ~0x007FU));
}

}  // namespace joule::vdrive
