// SPDX-License-Identifier: Apache-2.0
// One AxisController through every phase, without a bus: a scripted CiA 402 drive answers each
// RPDO the controller makes with the TPDOs of the next SYNC, and a recording port stands in for
// the cycle (its events, and the faults it would fan out to the other axes).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "joule/daemon/axis_controller.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr std::uint16_t kSwitchOnDisabled = 0x0250, kReadyToSwitchOn = 0x0231, kSwitchedOn = 0x0233,
                        kOperationEnabled = 0x0637, kQuickStopActive = 0x0217, kFault = 0x0218;

// A drive as the controller sees it over its PDOs (RPDO 0x202: controlword, target; TPDO 0x182:
// statusword, position, current; TPDO 0x282: velocity), following its CSP targets a period late.
class ScriptedDrive {
 public:
  explicit ScriptedDrive(double period_s) : period_s_(period_s) {}
  bool follows = true;         // false: stuck where it is (a blocked axis)
  unsigned homing_cycles = 5;  // cycles of bit 4 high before it reports homing attained
  std::int32_t position = 0;

  // The RPDO of this cycle (before the SYNC).
  void take(const canopen::Frame& rpdo) {
    ASSERT_EQ(rpdo.id(), 0x202U);
    ASSERT_EQ(rpdo.dlc(), 6U);
    controlwords.push_back(static_cast<std::uint16_t>(rpdo[0] | rpdo[1] << 8));
    targets.push_back(static_cast<std::int32_t>(static_cast<std::uint32_t>(rpdo[2]) | rpdo[3] << 8 | rpdo[4] << 16 |
                                                static_cast<std::uint32_t>(rpdo[5]) << 24));
    transition(controlwords.back());
  }
  // Its answer to the SYNC.
  std::vector<canopen::Frame> answer() {
    const std::int32_t before = position;
    if (state == kOperationEnabled && follows && !homing) position = targets.back();
    velocity = static_cast<std::int32_t>(std::lround((position - before) / period_s_));
    std::uint16_t sw = state;
    if (homing && state == kOperationEnabled) sw = (bit4_cycles >= homing_cycles ? 0x1637 : 0x0237);
    const auto p = static_cast<std::uint32_t>(position);
    const auto v = static_cast<std::uint32_t>(velocity);
    const std::array<std::uint8_t, 8> t1{static_cast<std::uint8_t>(sw),
                                         static_cast<std::uint8_t>(sw >> 8),
                                         static_cast<std::uint8_t>(p),
                                         static_cast<std::uint8_t>(p >> 8),
                                         static_cast<std::uint8_t>(p >> 16),
                                         static_cast<std::uint8_t>(p >> 24),
                                         0,
                                         0};
    const std::array<std::uint8_t, 4> t2{static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8),
                                         static_cast<std::uint8_t>(v >> 16), static_cast<std::uint8_t>(v >> 24)};
    return {canopen::Frame::data(0x182, t1), canopen::Frame::data(0x282, t2)};
  }
  void fail() { state = kFault; }

  std::uint16_t state = kSwitchOnDisabled;
  bool homing = false;  // in homing mode (the worker switched it over SDO)
  unsigned bit4_cycles = 0;
  std::int32_t velocity = 0;
  std::vector<std::uint16_t> controlwords;
  std::vector<std::int32_t> targets;

 private:
  void transition(std::uint16_t cw) {
    const bool reset_edge = (cw & 0x80) != 0 && (last_cw_ & 0x80) == 0;
    last_cw_ = cw;
    bit4_cycles = homing && (cw & 0x10) != 0 ? bit4_cycles + 1 : 0;
    if (state == kFault) {
      if (reset_edge) state = kSwitchOnDisabled;
      return;
    }
    if ((cw & 0x02) == 0) {  // disable voltage
      state = kSwitchOnDisabled;
    } else if ((cw & 0x04) == 0) {  // quick stop
      state = state == kOperationEnabled || state == kQuickStopActive ? kQuickStopActive : kSwitchOnDisabled;
    } else if ((cw & 0x8F) == 0x06) {
      if (state != kQuickStopActive) state = kReadyToSwitchOn;
    } else if ((cw & 0x8F) == 0x07) {
      if (state == kReadyToSwitchOn || state == kOperationEnabled) state = kSwitchedOn;
    } else if ((cw & 0x8F) == 0x0F) {
      if (state == kSwitchedOn) state = kOperationEnabled;
      if (state == kReadyToSwitchOn) state = kSwitchedOn;
    }
  }
  double period_s_;
  std::uint16_t last_cw_ = 0;
};

class RecordingPort final : public AxisPort {
 public:
  void emit(const Event& event) noexcept override { events.push_back(event); }
  void axis_faulted(std::size_t index, Reason reason) noexcept override { faults.push_back({index, reason}); }
  std::vector<Event> events;
  std::vector<std::pair<std::size_t, Reason>> faults;
  std::optional<Event> last(Event::Type type) const {
    for (auto it = events.rbegin(); it != events.rend(); ++it) {
      if (it->type == type) return *it;
    }
    return std::nullopt;
  }
};

constexpr double kIncPerRad = 4096.0 / (2.0 * 3.141592653589793);

class AxisControllerTest : public ::testing::Test {
 protected:
  AxisControllerTest() : drive(0.002) {
    setup.node = 2;
    setup.mode = drives::StreamMode::kCsp;
    setup.units.increments_per_revolution = 4096;
    setup.units.rated_current_a = 2.0;
    setup.units.rated_torque_nm = 0.2;
    setup.motor.inertia_kg_m2 = 1e-4;
    setup.motor.resistance_ohm = 1.0;
    setup.motor.torque_constant_nm_a = 0.1;
    setup.motion.velocity = 50.0;
    setup.motion.acceleration = 500.0;
    setup.following_error_rad = 0.5;
    setup.quick_stop_deceleration_rad_s2 = 500.0;
  }
  void make(std::size_t index = 3) { axis.emplace(index, setup, 2ms, port); }
  // One cycle: last SYNC's answer in, the step, the RPDO to the drive, the SYNC.
  void cycle() {
    for (const canopen::Frame& f : answer) EXPECT_TRUE(axis->on_frame(f, now, syncs));
    canopen::Frame rpdo;
    const AxisTick tick{now, ++cycles, syncs, false};
    (void)axis->step(tick, rpdo);
    drive.take(rpdo);
    axis->on_sync();
    ++syncs;
    answer = drive.answer();
    now += 2ms;
  }
  bool run_until(const std::function<bool()>& done, int limit = 5000) {
    for (int i = 0; i < limit; ++i) {
      if (done()) return true;
      cycle();
    }
    return done();
  }
  std::size_t count(Event::Type type) const {
    return static_cast<std::size_t>(
        std::count_if(port.events.begin(), port.events.end(), [&](const Event& e) { return e.type == type; }));
  }
  void enable() {
    make();
    for (int i = 0; i < 5; ++i) cycle();  // the samples confirm each other
    axis->enable(now);
    ASSERT_TRUE(run_until([&] { return count(Event::Type::kEnabled) == 1; }));
    ASSERT_EQ(axis->not_ready(Activity::kMove, false), Reason::kNone);
  }
  profiles::Profile move_of(double theta_rad, double duration_s) {
    return profiles::plan_move(profiles::Kind::kTrapezoid, theta_rad, duration_s).profile;
  }

  AxisSetup setup;
  RecordingPort port;
  ScriptedDrive drive;
  std::optional<AxisController> axis;
  std::vector<canopen::Frame> answer;
  Clock::time_point now{};
  std::uint64_t cycles = 0, syncs = 0;
};

TEST_F(AxisControllerTest, a_move_goes_from_holding_through_moving_and_settling_to_completed) {
  ASSERT_NO_FATAL_FAILURE(enable());
  EXPECT_EQ(axis->phase(), Phase::kHolding);
  EXPECT_EQ(drive.controlwords.back(), 0x000F);
  axis->start_move(7, move_of(2.0, 0.2));
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kBusy);
  const std::size_t first = drive.targets.size();
  bool settling = false;
  ASSERT_TRUE(run_until([&] {
    settling = settling || axis->phase() == Phase::kSettling;
    return count(Event::Type::kMoveFinished) == 1;
  }));
  EXPECT_TRUE(settling);
  EXPECT_EQ(axis->phase(), Phase::kHolding);
  const Event e = *port.last(Event::Type::kMoveFinished);
  EXPECT_EQ(e.axis, 3U);
  EXPECT_EQ(e.move_id, 7U);
  EXPECT_EQ(e.result, MoveResult::kCompleted);
  EXPECT_TRUE(e.measurement.settled);
  EXPECT_NEAR(e.measurement.final_position_rad, 2.0, 1e-3);
  EXPECT_NEAR(e.measurement.elapsed_s, 0.2, 0.02);
  // Every target of the move lies between its start and its end, and they never go back.
  for (std::size_t i = first; i < drive.targets.size(); ++i) {
    EXPECT_GE(drive.targets[i], 0);
    EXPECT_LE(drive.targets[i], static_cast<std::int32_t>(std::lround(2.0 * kIncPerRad)));
    if (i > first) {
      EXPECT_GE(drive.targets[i], drive.targets[i - 1]);
    }
  }
  EXPECT_TRUE(port.faults.empty());
}

TEST_F(AxisControllerTest, a_stop_ramps_down_within_the_acceleration_limit_and_ends_the_move_stopped) {
  ASSERT_NO_FATAL_FAILURE(enable());
  axis->start_move(8, move_of(10.0, 1.0));
  for (int i = 0; i < 200; ++i) cycle();  // into the move, at speed
  axis->stop(MoveResult::kStopped, Reason::kStopCommand);
  EXPECT_EQ(axis->phase(), Phase::kStopping);
  const std::size_t from = drive.targets.size();
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kMoveFinished) == 1; }));
  const Event e = *port.last(Event::Type::kMoveFinished);
  EXPECT_EQ(e.result, MoveResult::kStopped);
  EXPECT_EQ(e.reason, Reason::kStopCommand);
  EXPECT_LT(e.measurement.final_position_rad, 10.0);
  // The velocity of the targets falls by no more than the limit allows each period, from the
  // last target of the move on, and the ramp takes as long as that needs.
  const double dv_max = setup.motion.acceleration * 0.002 * kIncPerRad * 0.002;
  const double v0 = static_cast<double>(drive.targets[from - 1] - drive.targets[from - 2]);  // inc per period
  EXPECT_GT(v0, 10.0);
  EXPECT_GE(static_cast<double>(drive.targets.size() - from), v0 / dv_max - 2.0);
  for (std::size_t i = from - 1; i + 1 < drive.targets.size(); ++i) {
    const double dv = static_cast<double>(drive.targets[i + 1] - 2 * drive.targets[i] + drive.targets[i - 1]);
    EXPECT_LE(std::abs(dv), dv_max + 2.0) << "at " << i;
  }
  EXPECT_TRUE(port.faults.empty());
}

TEST_F(AxisControllerTest, a_following_error_quick_stops_the_drive_reports_the_fault_and_disables_once_it_rests) {
  ASSERT_NO_FATAL_FAILURE(enable());
  axis->start_move(9, move_of(10.0, 1.0));
  for (int i = 0; i < 100; ++i) cycle();
  drive.follows = false;  // blocked
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kMoveFinished) == 1; }));
  const Event e = *port.last(Event::Type::kMoveFinished);
  EXPECT_EQ(e.result, MoveResult::kFault);
  EXPECT_EQ(e.reason, Reason::kFollowingError);
  ASSERT_EQ(port.faults.size(), 1U);
  EXPECT_EQ(port.faults[0], (std::pair<std::size_t, Reason>{3, Reason::kFollowingError}));
  ASSERT_TRUE(port.last(Event::Type::kQuickStop));
  cycle();
  EXPECT_EQ(drive.controlwords.back() & 0x0F, 0x02) << "Quick Stop";
  EXPECT_EQ(drive.state, kQuickStopActive);
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kQuickStopRested) == 1; }));
  cycle();
  EXPECT_EQ(drive.controlwords.back() & 0x0F, 0x07) << "Disable Operation once it rests";
  EXPECT_NE(axis->not_ready(Activity::kMove, false), Reason::kNone);
}

TEST_F(AxisControllerTest, homing_gives_the_edge_of_bit_4_and_ends_when_the_drive_reports_it_attained) {
  setup.needs_homing = true;
  ASSERT_NO_FATAL_FAILURE(make());
  for (int i = 0; i < 5; ++i) cycle();
  axis->enable(now);
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kEnabled) == 1; }));
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kNotHomed);
  ASSERT_EQ(axis->not_ready(Activity::kHoming, false), Reason::kNone);
  drive.homing = true;
  axis->start_homing(false);
  EXPECT_EQ(axis->phase(), Phase::kHoming);
  const std::size_t from = drive.controlwords.size();
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kHomingFinished) == 1; }));
  EXPECT_EQ(drive.controlwords[from] & 0x10, 0) << "one cycle low first, for the edge";
  EXPECT_NE(drive.controlwords[from + 1] & 0x10, 0);
  const Event e = *port.last(Event::Type::kHomingFinished);
  EXPECT_EQ(e.result, MoveResult::kCompleted);
  cycle();
  EXPECT_EQ(drive.controlwords.back() & 0x10, 0) << "bit 4 low once it ended";
  drive.homing = false;
  axis->home_done(true);
  EXPECT_EQ(axis->phase(), Phase::kHolding);
  for (int i = 0; i < 3; ++i) cycle();
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kNone);
}

TEST_F(AxisControllerTest, a_drive_fault_and_a_lost_heartbeat_end_the_move_as_faults_named_to_the_cycle) {
  ASSERT_NO_FATAL_FAILURE(enable());
  axis->start_move(10, move_of(10.0, 1.0));
  for (int i = 0; i < 50; ++i) cycle();
  axis->on_emcy(0x2310, 0x03);
  drive.fail();
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kMoveFinished) == 1; }));
  Event e = *port.last(Event::Type::kMoveFinished);
  EXPECT_EQ(e.reason, Reason::kDriveFault);
  EXPECT_EQ(e.error_code, 0x2310);
  ASSERT_TRUE(port.last(Event::Type::kDriveFault));
  EXPECT_EQ(port.last(Event::Type::kDriveFault)->error_code, 0x2310);
  ASSERT_TRUE(port.last(Event::Type::kEmcy));
  EXPECT_EQ(port.faults.back().second, Reason::kDriveFault);
  // Fault reset and enable again; then the heartbeat goes in a move.
  axis->enable(now);
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kEnabled) == 2; }));
  axis->start_move(11, move_of(-5.0, 1.0));
  for (int i = 0; i < 50; ++i) cycle();
  axis->on_heartbeat_lost();
  e = *port.last(Event::Type::kMoveFinished);
  EXPECT_EQ(e.move_id, 11U);
  EXPECT_EQ(e.reason, Reason::kHeartbeatLost);
  EXPECT_EQ(port.faults.back().second, Reason::kHeartbeatLost);
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kLost);
  axis->on_heartbeat_recovered();
  EXPECT_TRUE(port.last(Event::Type::kHeartbeatRecovered));
}

TEST_F(AxisControllerTest, what_keeps_an_axis_from_moving_is_decided_in_one_place) {
  ASSERT_NO_FATAL_FAILURE(make());
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kFeedbackLost) << "no trusted sample yet";
  for (int i = 0; i < 5; ++i) cycle();
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kNotEnabled);
  axis->enable(now);
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kEnabled) == 1; }));
  EXPECT_EQ(axis->not_ready(Activity::kMove, true), Reason::kShutdown);
  axis->on_boot();
  EXPECT_EQ(axis->not_ready(Activity::kMove, false), Reason::kLost) << "a node that booted needs its setup";
  EXPECT_TRUE(port.last(Event::Type::kBooted));
}

}  // namespace
}  // namespace joule::daemon
