// SPDX-License-Identifier: Apache-2.0
// The CiA 402 state machine: statusword decoding against the standard's table for every one of
// the 65 536 statuswords, controlword commands, and the enabler against a model drive.
#include "joule/drives/cia402.hpp"

#include <gtest/gtest.h>

#include "joule/drives/enabler.hpp"

namespace joule::drives {
namespace {

using namespace std::chrono_literals;

struct Pattern {
  std::uint16_t mask, value;
  State state;
};
// CiA 402 table 30 (statusword bits 0-3, 5, 6).
constexpr Pattern kTable[] = {
    {0x4F, 0x00, State::kNotReadyToSwitchOn},  {0x4F, 0x40, State::kSwitchOnDisabled},
    {0x6F, 0x21, State::kReadyToSwitchOn},     {0x6F, 0x23, State::kSwitchedOn},
    {0x6F, 0x27, State::kOperationEnabled},    {0x6F, 0x07, State::kQuickStopActive},
    {0x4F, 0x0F, State::kFaultReactionActive}, {0x4F, 0x08, State::kFault},
};

TEST(Cia402, every_statusword_decodes_as_the_standards_table_says) {
  int defined = 0;
  for (unsigned sw = 0; sw <= 0xFFFF; ++sw) {
    const auto w = static_cast<std::uint16_t>(sw);
    const State got = decode_state(w);
    bool matched = false;
    for (const Pattern& p : kTable) {
      if ((w & p.mask) == p.value) {
        ASSERT_EQ(got, p.state) << std::hex << sw;
        matched = true;
      }
    }
    if (matched) {
      ++defined;
    } else {
      // Undefined patterns never read as a state in which the drive is powered and usable.
      EXPECT_NE(got, State::kOperationEnabled) << std::hex << sw;
      EXPECT_NE(got, State::kSwitchedOn) << std::hex << sw;
    }
  }
  EXPECT_EQ(defined, 4 * 2048 + 4 * 1024);  // five masked bits for four states, six for the other four
}

TEST(Cia402, typical_statuswords) {
  EXPECT_EQ(decode_state(0x0250), State::kSwitchOnDisabled);
  EXPECT_EQ(decode_state(0x0231), State::kReadyToSwitchOn);
  EXPECT_EQ(decode_state(0x0233), State::kSwitchedOn);
  EXPECT_EQ(decode_state(0x0637), State::kOperationEnabled);
  EXPECT_EQ(decode_state(0x0617), State::kQuickStopActive);
  EXPECT_EQ(decode_state(0x021F), State::kFaultReactionActive);
  EXPECT_EQ(decode_state(0x0218), State::kFault);
  EXPECT_EQ(to_string(State::kQuickStopActive), "Quick stop active");
}

TEST(Cia402, commands_towards_operation_enabled) {
  struct Row {
    State from;
    std::optional<Command> command;
  };
  const Row rows[] = {
      {State::kNotReadyToSwitchOn, std::nullopt},
      {State::kSwitchOnDisabled, Command::kShutdown},
      {State::kReadyToSwitchOn, Command::kSwitchOn},
      {State::kSwitchedOn, Command::kEnableOperation},
      {State::kOperationEnabled, Command::kEnableOperation},
      {State::kQuickStopActive, Command::kDisableVoltage},
      {State::kFaultReactionActive, std::nullopt},
      {State::kFault, Command::kFaultReset},
  };
  for (const Row& r : rows) EXPECT_EQ(command_towards_enabled(r.from), r.command) << to_string(r.from);
  EXPECT_EQ(static_cast<int>(Command::kShutdown), 0x06);
  EXPECT_EQ(static_cast<int>(Command::kSwitchOn), 0x07);
  EXPECT_EQ(static_cast<int>(Command::kEnableOperation), 0x0F);
  EXPECT_EQ(static_cast<int>(Command::kQuickStop), 0x02);
  EXPECT_EQ(static_cast<int>(Command::kFaultReset), 0x80);
  EXPECT_EQ(command_towards_disabled(State::kOperationEnabled), Command::kDisableOperation);
  EXPECT_EQ(command_towards_disabled(State::kSwitchedOn), Command::kDisableVoltage);
}

TEST(Cia402, supported_mode_bits_of_0x6502) {
  EXPECT_EQ(supported_mode_bit(Mode::kProfilePosition), 1U << 0);
  EXPECT_EQ(supported_mode_bit(Mode::kProfileVelocity), 1U << 2);
  EXPECT_EQ(supported_mode_bit(Mode::kHoming), 1U << 5);
  EXPECT_EQ(supported_mode_bit(Mode::kCyclicSynchronousPosition), 1U << 7);
  EXPECT_EQ(supported_mode_bit(Mode::kCyclicSynchronousVelocity), 1U << 8);
  EXPECT_EQ(supported_mode_bit(Mode::kCyclicSynchronousTorque), 1U << 9);
}

// A drive that follows the controlword as CiA 402 figure 40 says, one transition per cycle.
struct ModelDrive {
  State state = State::kSwitchOnDisabled;
  bool fault_clears = true;
  bool ignores_enable = false;
  bool last_bit7 = false;
  std::uint16_t statusword() const {
    switch (state) {
      case State::kNotReadyToSwitchOn: return 0x0000;
      case State::kSwitchOnDisabled: return 0x0250;
      case State::kReadyToSwitchOn: return 0x0231;
      case State::kSwitchedOn: return 0x0233;
      case State::kOperationEnabled: return 0x0237;
      case State::kQuickStopActive: return 0x0217;
      case State::kFaultReactionActive: return 0x021F;
      case State::kFault: return 0x0218;
    }
    return 0;
  }
  void apply(std::uint16_t cw) {
    const bool bit7 = (cw & 0x80) != 0, rising = bit7 && !last_bit7;
    last_bit7 = bit7;
    const std::uint16_t c = cw & 0x0F;
    switch (state) {
      case State::kNotReadyToSwitchOn: state = State::kSwitchOnDisabled; break;
      case State::kFaultReactionActive: state = State::kFault; break;
      case State::kFault:
        if (rising && fault_clears) state = State::kSwitchOnDisabled;
        break;
      case State::kSwitchOnDisabled:
        if ((c & 0x07) == 0x06) state = State::kReadyToSwitchOn;
        break;
      case State::kReadyToSwitchOn:
        if ((c & 0x07) == 0x07) state = State::kSwitchedOn;
        if ((c & 0x02) == 0) state = State::kSwitchOnDisabled;
        break;
      case State::kSwitchedOn:
        if (c == 0x0F && !ignores_enable) state = State::kOperationEnabled;
        if ((c & 0x02) == 0) state = State::kSwitchOnDisabled;
        break;
      case State::kOperationEnabled:
        if ((c & 0x06) == 0x02) state = State::kQuickStopActive;
        if ((c & 0x02) == 0) state = State::kSwitchOnDisabled;
        break;
      case State::kQuickStopActive:
        if ((c & 0x02) == 0) state = State::kSwitchOnDisabled;
        break;
    }
  }
};

TEST(Enabler, brings_a_drive_from_every_state_to_operation_enabled) {
  for (State start : {State::kNotReadyToSwitchOn, State::kSwitchOnDisabled, State::kReadyToSwitchOn, State::kSwitchedOn,
                      State::kOperationEnabled, State::kQuickStopActive, State::kFaultReactionActive, State::kFault}) {
    ModelDrive drive{start};
    Enabler enabler;
    auto t = std::chrono::steady_clock::time_point{};
    enabler.start(t);
    int cycles = 0;
    while (enabler.status() == EnableStatus::kInProgress && cycles < 100) {
      drive.apply(enabler.step(drive.statusword(), t));
      t += 10ms;
      ++cycles;
    }
    EXPECT_EQ(enabler.status(), EnableStatus::kEnabled) << to_string(start);
    EXPECT_EQ(drive.state, State::kOperationEnabled) << to_string(start);
    EXPECT_LT(cycles, 40) << to_string(start);
  }
}

TEST(Enabler, a_fault_that_does_not_clear_is_reported_with_its_error_code) {
  ModelDrive drive{State::kFault};
  drive.fault_clears = false;
  Enabler enabler(EnablerConfig{2000ms, 2, 100ms});
  auto t = std::chrono::steady_clock::time_point{};
  enabler.start(t);
  enabler.set_error_code(0x8611);
  int rising_edges = 0;
  bool last = false;
  for (int i = 0; i < 200 && enabler.status() == EnableStatus::kInProgress; ++i) {
    const std::uint16_t cw = enabler.step(drive.statusword(), t);
    const bool bit7 = (cw & 0x80) != 0;
    if (bit7 && !last) ++rising_edges;
    last = bit7;
    drive.apply(cw);
    t += 10ms;
  }
  EXPECT_EQ(enabler.status(), EnableStatus::kFailed);
  EXPECT_EQ(rising_edges, 2);
  EXPECT_TRUE(enabler.failure().fault);
  EXPECT_EQ(describe(enabler.failure(), 2000ms), "Fault not cleared by fault reset (error code 0x8611)");
}

TEST(Enabler, a_drive_stuck_in_a_state_times_out_naming_it) {
  ModelDrive drive{State::kSwitchOnDisabled};
  drive.ignores_enable = true;
  Enabler enabler(EnablerConfig{500ms, 1, 100ms});
  auto t = std::chrono::steady_clock::time_point{};
  enabler.start(t);
  for (int i = 0; i < 200 && enabler.status() == EnableStatus::kInProgress; ++i) {
    drive.apply(enabler.step(drive.statusword(), t));
    t += 10ms;
  }
  EXPECT_EQ(enabler.status(), EnableStatus::kFailed);
  EXPECT_EQ(enabler.failure().state, State::kSwitchedOn);
  EXPECT_EQ(describe(enabler.failure(), 500ms), "timed out in state Switched on after 500 ms");
}

TEST(Enabler, an_enabled_drive_that_falls_out_is_noticed) {
  ModelDrive drive{State::kOperationEnabled};
  Enabler enabler;
  auto t = std::chrono::steady_clock::time_point{};
  enabler.start(t);
  drive.apply(enabler.step(drive.statusword(), t));
  EXPECT_EQ(enabler.status(), EnableStatus::kEnabled);
  drive.state = State::kFault;
  EXPECT_EQ(enabler.step(drive.statusword(), t + 10ms), 0x0000);
  EXPECT_EQ(enabler.status(), EnableStatus::kIdle);
}

}  // namespace
}  // namespace joule::drives
