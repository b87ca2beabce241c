// SPDX-License-Identifier: Apache-2.0
// The drive-side state machine, table by table, and the master's enabler driving it.
#include "joule/vdrive/cia402_slave.hpp"

#include <gtest/gtest.h>

#include "joule/drives/enabler.hpp"

namespace joule::vdrive {
using namespace joule::drives;
namespace {

using namespace std::chrono_literals;

struct Row {
  State from;
  std::uint16_t controlword;
  State to;
  const char* transition;
};

TEST(Cia402Slave, transitions_follow_the_standards_figure) {
  const Row rows[] = {
      {State::kNotReadyToSwitchOn, 0x0000, State::kSwitchOnDisabled, "1"},
      {State::kSwitchOnDisabled, 0x0006, State::kReadyToSwitchOn, "2"},
      {State::kSwitchOnDisabled, 0x0007, State::kSwitchOnDisabled, "no 3 from SOD"},
      {State::kReadyToSwitchOn, 0x0007, State::kSwitchedOn, "3"},
      {State::kReadyToSwitchOn, 0x000F, State::kSwitchedOn, "3 (switch on + enable)"},
      {State::kSwitchedOn, 0x000F, State::kOperationEnabled, "4"},
      {State::kOperationEnabled, 0x0007, State::kSwitchedOn, "5"},
      {State::kSwitchedOn, 0x0006, State::kReadyToSwitchOn, "6"},
      {State::kReadyToSwitchOn, 0x0000, State::kSwitchOnDisabled, "7 disable voltage"},
      {State::kReadyToSwitchOn, 0x0002, State::kSwitchOnDisabled, "7 quick stop"},
      {State::kOperationEnabled, 0x0006, State::kReadyToSwitchOn, "8"},
      {State::kOperationEnabled, 0x0000, State::kSwitchOnDisabled, "9"},
      {State::kSwitchedOn, 0x0002, State::kSwitchOnDisabled, "10"},
      {State::kOperationEnabled, 0x0002, State::kQuickStopActive, "11"},
      {State::kQuickStopActive, 0x0000, State::kSwitchOnDisabled, "12 disable voltage"},
      {State::kQuickStopActive, 0x000F, State::kQuickStopActive, "no 16 with option code 2"},
      {State::kOperationEnabled, 0x010F, State::kOperationEnabled, "halt keeps the state"},
  };
  for (const Row& r : rows) EXPECT_EQ(slave_next_state(r.from, r.controlword, {}), r.to) << r.transition;
  SlaveEvents stop_done;
  stop_done.quick_stop_done = true;
  EXPECT_EQ(slave_next_state(State::kQuickStopActive, 0x0002, stop_done), State::kSwitchOnDisabled);  // 12
  SlaveEvents option6;
  option6.quick_stop_option = 6;
  option6.quick_stop_done = true;
  EXPECT_EQ(slave_next_state(State::kQuickStopActive, 0x0002, option6), State::kQuickStopActive);
  EXPECT_EQ(slave_next_state(State::kQuickStopActive, 0x000F, option6), State::kOperationEnabled);  // 16
  SlaveEvents fault;
  fault.fault = true;
  for (State s : {State::kSwitchOnDisabled, State::kReadyToSwitchOn, State::kSwitchedOn, State::kOperationEnabled,
                  State::kQuickStopActive}) {
    EXPECT_EQ(slave_next_state(s, 0x000F, fault), State::kFaultReactionActive);  // 13
  }
  SlaveEvents done;
  done.fault_reaction_done = true;
  done.fault = true;
  EXPECT_EQ(slave_next_state(State::kFaultReactionActive, 0, done), State::kFault);  // 14
  SlaveEvents reset;
  reset.fault_reset_edge = true;
  EXPECT_EQ(slave_next_state(State::kFault, 0x0080, reset), State::kSwitchOnDisabled);  // 15
  reset.fault = true;
  EXPECT_EQ(slave_next_state(State::kFault, 0x0080, reset), State::kFault);  // the fault is still there
}

TEST(Cia402Slave, statuswords_decode_back_to_their_state) {
  for (State s : {State::kNotReadyToSwitchOn, State::kSwitchOnDisabled, State::kReadyToSwitchOn, State::kSwitchedOn,
                  State::kOperationEnabled, State::kQuickStopActive, State::kFaultReactionActive, State::kFault}) {
    EXPECT_EQ(decode_state(slave_statusword(s)), s) << to_string(s);
    EXPECT_EQ(
        decode_state(slave_statusword(s, statusword::kRemote | statusword::kTargetReached | statusword::kWarning)), s);
  }
  EXPECT_EQ(slave_statusword(State::kOperationEnabled), 0x0237);
  EXPECT_EQ(slave_statusword(State::kSwitchOnDisabled), 0x0240);
}

TEST(Cia402Slave, the_masters_enabler_brings_it_to_operation_enabled_and_through_a_fault) {
  State s = State::kNotReadyToSwitchOn;
  Enabler enabler;
  auto t = std::chrono::steady_clock::time_point{};
  enabler.start(t);
  bool last_bit7 = false;
  SlaveEvents e;
  e.fault = true;  // a fault present at power-on, cleared after the reaction
  for (int i = 0; i < 100 && enabler.status() == EnableStatus::kInProgress; ++i) {
    const std::uint16_t cw = enabler.step(slave_statusword(s), t);
    e.fault_reset_edge = (cw & 0x80) != 0 && !last_bit7;
    last_bit7 = (cw & 0x80) != 0;
    e.fault_reaction_done = s == State::kFaultReactionActive;
    if (s == State::kFault) e.fault = false;
    s = slave_next_state(s, cw, e);
    t += 10ms;
  }
  EXPECT_EQ(enabler.status(), EnableStatus::kEnabled);
  EXPECT_EQ(s, State::kOperationEnabled);
}

}  // namespace
}  // namespace joule::vdrive
