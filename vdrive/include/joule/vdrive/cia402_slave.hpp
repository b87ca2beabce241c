// SPDX-License-Identifier: Apache-2.0
#pragma once
// The drive side of the CiA 402 state machine (figure 40 of IEC 61800-7-201), as pure functions
// for joule-vdrive: the next state for a controlword, and the statusword of a state.

#include <cstdint>

#include "joule/drives/cia402.hpp"

namespace joule::vdrive {

struct SlaveEvents {
  bool fault = false;                  // a fault is present (transition 13)
  bool fault_reaction_done = false;    // transition 14
  bool quick_stop_done = false;        // the quick stop ramp ended (transition 12 for option codes 1-4)
  bool fault_reset_edge = false;       // bit 7 rose this cycle (transition 15)
  std::int16_t quick_stop_option = 2;  // 0x605A: 1-4 end in Switch on disabled, 5-8 stay in Quick stop active
};

// One transition at most per call, as a drive processes one controlword per cycle.
drives::State slave_next_state(drives::State state, std::uint16_t controlword, const SlaveEvents& events) noexcept;

// The state bits (0-3, 5, 6) and voltage enabled (4), with `other` bits (remote, target reached,
// mode-specific, warning) or-ed in.
std::uint16_t slave_statusword(drives::State state, std::uint16_t other = drives::statusword::kRemote) noexcept;

}  // namespace joule::vdrive
