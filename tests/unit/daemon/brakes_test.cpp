// SPDX-License-Identifier: Apache-2.0
// The holding-brake sequences on their own, against a fake cycle, SDO writer and log: release
// after Operation Enabled, stop-hold-engage-disable, the shutdown that waits for the brakes,
// a full command queue, a full SDO queue and a failed brake write.
#include "joule/daemon/brakes.hpp"

#include <gtest/gtest.h>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::FakeCycle;
using testing::FakeLog;
using testing::FakeSdo;
using Phase = BrakeSequencer::Phase;
using Clock = BrakeSequencer::Clock;

config::Config two_axes() {
  config::Config c;
  c.axes.resize(2);
  c.axes[0].name = "lift";
  c.axes[0].node = 2;
  c.axes[0].brake.control = config::BrakeConfig::Control::kJouled;
  c.axes[0].brake.release_delay = 100ms;
  c.axes[0].brake.engage_delay = 200ms;
  c.axes[1].name = "wheel";  // no brake
  c.axes[1].node = 3;
  return c;
}

struct Brakes : ::testing::Test {
  config::Config config = two_axes();
  FakeCycle cycle{2};
  FakeSdo sdo;
  FakeLog log;
  BrakeSequencer brakes{config, cycle, sdo, log};
  Clock::time_point t{};
  void pass(std::chrono::milliseconds dt = 10ms) { brakes.update(cycle.status(), t += dt); }
  // Enabled, and the brake released after its delay.
  void released() {
    cycle.enable(0);
    pass();
    ASSERT_EQ(sdo.queued.size(), 1U);
    brakes.written(sdo.complete(true), t);
    pass(100ms);
    ASSERT_EQ(brakes.phase(0), Phase::kReleased);
  }
};

TEST_F(Brakes, a_brake_is_released_after_operation_enabled_and_moves_wait_for_its_delay) {
  EXPECT_TRUE(brakes.has_brake(0));
  EXPECT_FALSE(brakes.has_brake(1));
  EXPECT_EQ(brakes.braked(0b11), 0b01U);
  pass();
  EXPECT_TRUE(sdo.queued.empty()) << "not enabled: nothing written";
  EXPECT_NE(brakes.refusal(0).find("its brake is engaged"), std::string::npos);
  cycle.enable(0);
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  EXPECT_EQ(sdo.queued[0].index, 0x60FE);
  EXPECT_EQ(sdo.queued[0].sub, 1);
  EXPECT_EQ(sdo.queued[0].value, 0);  // bit 0 cleared: released
  EXPECT_EQ(brakes.phase(0), Phase::kReleasing);
  EXPECT_NE(brakes.refusal(0).find("being released"), std::string::npos);
  pass(500ms);
  EXPECT_EQ(brakes.phase(0), Phase::kReleasing) << "the delay counts from the drive's confirmation";
  brakes.written(sdo.complete(true), t);
  pass(50ms);
  EXPECT_EQ(brakes.phase(0), Phase::kReleasing);
  pass(50ms);
  EXPECT_EQ(brakes.phase(0), Phase::kReleased);
  EXPECT_EQ(brakes.refusal(0), "");
  EXPECT_EQ(brakes.refusal(1), "") << "an axis without a brake is never refused for it";
}

TEST_F(Brakes, a_disable_stops_holds_engages_and_disables_after_the_engage_delay) {
  ASSERT_NO_FATAL_FAILURE(released());
  sdo.queued.clear();
  brakes.stop_then_disable(0b11, cycle.status());
  ASSERT_EQ(cycle.of(Command::Type::kStop).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kStop)[0].axes, 0b01U) << "only the brake axis";
  EXPECT_TRUE(brakes.busy());
  cycle.axis(0).phase = daemon::Phase::kStopping;  // the cycle ramps it down
  pass();
  EXPECT_TRUE(sdo.queued.empty()) << "engaged only at rest";
  cycle.axis(0).phase = daemon::Phase::kHolding;
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  EXPECT_EQ(sdo.queued[0].value, 1);  // bit 0 set: engaged
  EXPECT_EQ(brakes.phase(0), Phase::kEngaging);
  // A slow bus: the drive confirms the brake output late; the axis stays powered until it has,
  // and through the engage delay after.
  pass(1s);
  EXPECT_TRUE(cycle.of(Command::Type::kDisable).empty()) << "disabled before the brake output was set";
  brakes.written(sdo.complete(true), t);
  pass(150ms);
  EXPECT_TRUE(cycle.of(Command::Type::kDisable).empty()) << "held through the engage delay";
  pass(60ms);
  ASSERT_EQ(cycle.of(Command::Type::kDisable).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kDisable)[0].axes, 0b01U);
  EXPECT_EQ(brakes.phase(0), Phase::kEngaged);
  EXPECT_FALSE(brakes.busy());
  // The cycle has not taken the disable yet: its status still says enabled. That is not a new
  // enable: the brake stays engaged.
  pass();
  EXPECT_EQ(sdo.queued.size(), 0U);
  EXPECT_EQ(brakes.phase(0), Phase::kEngaged);
  // Disabled, then enabled again: released again.
  cycle.disable(0);
  pass();
  cycle.enable(0);
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  EXPECT_EQ(sdo.queued[0].value, 0);
  EXPECT_EQ(brakes.phase(0), Phase::kReleasing);
}

// A brake write the drive refuses: an engage that failed leaves the axis enabled and holding
// (its brake is not known to be closed), a release that failed keeps moves refused.
TEST_F(Brakes, a_failed_engage_keeps_the_axis_powered_and_a_failed_release_keeps_moves_refused) {
  ASSERT_NO_FATAL_FAILURE(released());
  brakes.stop_then_disable(0b01, cycle.status());
  pass();  // holding: engage
  ASSERT_EQ(sdo.queued.size(), 1U);
  brakes.written(sdo.complete(false, "SDO timeout"), t);
  EXPECT_TRUE(log.has(Priority::kCritical, "could not be engaged: SDO timeout; the axis stays enabled"));
  pass(1s);
  EXPECT_TRUE(cycle.of(Command::Type::kDisable).empty());
  EXPECT_FALSE(brakes.busy());
  // Disabled some other way (its brake engaged again without power), then enabled: its release
  // fails, and the axis is not released.
  cycle.disable(0);
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  brakes.written(sdo.complete(true), t);
  cycle.enable(0);
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  brakes.written(sdo.complete(false, "SDO abort 0x08000000 (general error)", 0x08000000), t);
  pass(1s);
  EXPECT_EQ(brakes.phase(0), Phase::kEngaged);
  EXPECT_NE(brakes.refusal(0).find("engaged"), std::string::npos);
  EXPECT_TRUE(sdo.queued.empty()) << "not written again while it stays enabled";
}

TEST_F(Brakes, a_full_command_queue_refuses_the_stop_and_retries_the_disable) {
  ASSERT_NO_FATAL_FAILURE(released());
  cycle.full = true;
  EXPECT_THROW(brakes.stop_then_disable(0b01, cycle.status()), std::runtime_error);
  EXPECT_EQ(brakes.phase(0), Phase::kReleased) << "nothing changed";
  cycle.full = false;
  brakes.stop_then_disable(0b01, cycle.status());
  pass();  // holding: engage
  brakes.written(sdo.complete(true), t);
  pass(150ms);
  cycle.full = true;
  pass(60ms);  // the disable does not fit: kept for the next pass
  EXPECT_EQ(brakes.phase(0), Phase::kEngaging);
  EXPECT_TRUE(log.has(Priority::kError, "command queue is full"));
  cycle.full = false;
  pass(10ms);
  EXPECT_EQ(cycle.of(Command::Type::kDisable).size(), 1U);
}

TEST_F(Brakes, a_failed_or_unqueued_brake_write_is_logged_and_a_fault_engages_the_brake) {
  cycle.enable(0);
  sdo.full = true;
  pass();
  EXPECT_TRUE(log.has(Priority::kError, "cannot queue the brake command"));
  sdo.full = false;
  pass(100ms);
  EXPECT_EQ(brakes.phase(0), Phase::kReleased);
  // The drive faults: without power its brake closes; jouled engages it too.
  cycle.axis(0).state = drives::State::kFault;
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  EXPECT_EQ(sdo.queued[0].value, 1);
  EXPECT_EQ(brakes.phase(0), Phase::kEngaged);
  brakes.written(sdo.complete(false, "SDO abort 0x06090030 (value range exceeded)"), t);
  EXPECT_TRUE(log.has(Priority::kCritical, "could not be engaged: SDO abort 0x06090030"));
}

TEST_F(Brakes, jouleds_stop_waits_for_the_brakes_then_shuts_down_even_through_a_full_queue) {
  ASSERT_NO_FATAL_FAILURE(released());
  const auto deadline = brakes.begin_shutdown(cycle.status(), t);
  EXPECT_EQ(deadline, t + 200ms + 5s);
  EXPECT_EQ(cycle.of(Command::Type::kStop).size(), 1U);
  EXPECT_TRUE(cycle.of(Command::Type::kShutdown).empty()) << "the brake first";
  pass();  // at rest: engage
  brakes.written(sdo.complete(true), t);
  cycle.full = true;
  pass(250ms);  // engaged; the shutdown does not fit
  EXPECT_FALSE(brakes.shutdown_sent());
  EXPECT_TRUE(cycle.of(Command::Type::kDisable).empty()) << "at the stop the shutdown disables every drive";
  cycle.full = false;
  pass();
  EXPECT_EQ(cycle.of(Command::Type::kShutdown).size(), 1U);
  EXPECT_TRUE(brakes.shutdown_sent());
  // Nothing is released once jouled stops.
  sdo.queued.clear();
  cycle.disable(0);
  pass();
  cycle.enable(0);
  pass();
  EXPECT_TRUE(sdo.queued.empty());
}

TEST_F(Brakes, a_brake_axis_that_never_rests_is_shut_down_at_the_deadline) {
  ASSERT_NO_FATAL_FAILURE(released());
  cycle.axis(0).phase = daemon::Phase::kMoving;
  brakes.begin_shutdown(cycle.status(), t);
  for (int i = 0; i < 51; ++i) pass(100ms);
  EXPECT_TRUE(cycle.of(Command::Type::kShutdown).empty());
  pass(200ms);
  EXPECT_EQ(cycle.of(Command::Type::kShutdown).size(), 1U);
}

}  // namespace
}  // namespace joule::daemon
