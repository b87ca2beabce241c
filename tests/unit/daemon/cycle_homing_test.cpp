// SPDX-License-Identifier: Apache-2.0
// The cycle's side of homing (CiA 402 mode 6) against joule-vdrive on a loopback bus, SYNC by
// SYNC, with the worker's mode switches done by hand: moves wait for the homing, the drive gets
// its edge of bit 4, the end is taken from the statusword (completed, error, or jouled's
// timeout), the new origin is no position fault, and CSP resumes at the new position without a
// jump. A reboot forgets the home.
#include <cmath>
#include <numbers>

#include <random>

#include "cycle_harness.hpp"
#include "seed.hpp"

namespace joule::daemon::testing {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

class CycleHoming : public CycleTest {
 protected:
  drives::StreamMode mode = drives::StreamMode::kCsp;
  void start_homing_axis(int method, double home_switch_rad, std::chrono::milliseconds timeout = 5000ms) {
    customise_drive = [=](vdrive::VirtualDriveConfig& vc) {
      vc.switches.home_switch_rad = home_switch_rad;
      vc.switches.positive_limit_rad = 6.0;
      vc.switches.index_phase_rad = 0.5;
    };
    customise_setup = [=](drives::DriveSetupConfig& dc) {
      const double inc_per_rad = (1 << 20) / kTwoPi;
      drives::HomingSetup h;
      h.method = static_cast<std::int8_t>(method);
      h.speed_search = static_cast<std::uint32_t>(4.0 * inc_per_rad);
      h.speed_zero = static_cast<std::uint32_t>(1.0 * inc_per_rad);
      h.acceleration = static_cast<std::uint32_t>(50.0 * inc_per_rad);
      h.offset = static_cast<std::int32_t>(0.1 * inc_per_rad);
      dc.homing = h;
    };
    customise_axis = [=](AxisSetup& a) {
      a.needs_homing = true;
      a.homing_timeout = timeout;
    };
    start({mode});
  }
  void set_mode(drives::Mode to) {
    const auto m = static_cast<std::uint8_t>(static_cast<std::int8_t>(to));
    ASSERT_FALSE(nodes[0].drive->dictionary().write(drives::od::kModesOfOperation, 0, std::span(&m, 1)));
  }
  const Event* homing_end() const {
    for (const Event& e : events) {
      if (e.type == Event::Type::kHomingFinished) return &e;
    }
    return nullptr;
  }
  // What the worker does: homing mode, the cycle's homing, back to CSP.
  const Event* home() {
    set_mode(drives::Mode::kHoming);
    command(Command::Type::kHome, 1);
    if (!run_until([&] { return homing_end() != nullptr; }, 20s)) return nullptr;
    set_mode(drives::to_mode(mode));
    command(Command::Type::kHomeDone, 1);
    run_until([] { return false; }, 20ms);
    return homing_end();
  }
};

class CycleHomingModes : public CycleHoming, public ::testing::WithParamInterface<drives::StreamMode> {};

TEST_P(CycleHomingModes, moves_wait_for_the_homing_and_streaming_resumes_at_the_new_origin_without_a_jump) {
  mode = GetParam();
  start_homing_axis(19, 1.5);
  EXPECT_FALSE(cycle->status().axes[0].homed);
  const auto plan = profiles::plan_move(profiles::Kind::kOptimal, 1.0, 0.5);
  move(1, {plan.profile});
  tick();
  ASSERT_EQ(count(Event::Type::kMoveRefused), 1U);
  EXPECT_EQ(events.back().reason, Reason::kNotHomed);

  double worst_step = 0.0, last = nodes[0].drive->motor().position_rad();
  before_drives = [&] {
    const double p = nodes[0].drive->motor().position_rad();
    worst_step = std::max(worst_step, std::abs(p - last));
    last = p;
  };
  const Event* e = home();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->result, MoveResult::kCompleted);
  EXPECT_EQ(count(Event::Type::kPositionJump), 0U);  // the new origin is the homing's, not a fault
  EXPECT_EQ(count(Event::Type::kFeedbackRejected), 0U);
  EXPECT_TRUE(cycle->status().axes[0].homed);
  EXPECT_EQ(cycle->status().axes[0].phase, Phase::kHolding);
  // The home is the switch edge at 1.5 rad; the zero 0.1 rad above it.
  const double physical = nodes[0].drive->motor().position_rad();
  EXPECT_NEAR(cycle->status().axes[0].position_rad, physical - 1.6, 1e-5);
  EXPECT_LT(worst_step, 4.0 * 0.002 * 1.01);  // never faster than the search speed: no jump back to CSP

  const std::uint32_t id = move(1, {profiles::plan_move(profiles::Kind::kOptimal, -0.6, 0.5).profile});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kCompleted);
  EXPECT_NEAR(nodes[0].drive->motor().position_rad(), 1.6 + (physical - 1.6) - 0.6, 2e-3);

  // A reboot: the encoder lost its reference, and the axis its home.
  nodes[0].drive->on_frame(canopen::nmt_frame(canopen::NmtCommand::kResetNode, 2), t);
  run_until([&] { return count(Event::Type::kBooted) > 0; }, 200ms);
  EXPECT_FALSE(cycle->status().axes[0].homed);
}

INSTANTIATE_TEST_SUITE_P(CspAndCsv, CycleHomingModes,
                         ::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv),
                         [](const auto& param_info) { return std::string(drives::to_string(param_info.param)); });

TEST_F(CycleHoming, a_homing_error_and_a_timeout_end_the_homing_stopped_and_unhomed) {
  start_homing_axis(19, 8.0);  // the home switch lies beyond the positive limit at 6 rad
  const Event* e = home();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->result, MoveResult::kFault);
  EXPECT_EQ(e->reason, Reason::kHomingError);
  EXPECT_EQ(drives::decode_homing(e->statusword), drives::HomingStatus::kError);
  EXPECT_FALSE(cycle->status().axes[0].homed);
  EXPECT_NEAR(nodes[0].drive->motor().velocity_rad_s(), 0.0, 0.05);
  EXPECT_GE(nodes[0].drive->motor().position_rad(), 6.0);
}

TEST_F(CycleHoming, jouleds_timeout_stops_a_homing_that_never_ends) {
  start_homing_axis(17, 1.5, 400ms);  // no negative limit switch: it would search for ever
  const Event* e = home();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->reason, Reason::kHomingTimeout);
  EXPECT_FALSE(cycle->status().axes[0].homed);
  EXPECT_NEAR(nodes[0].drive->motor().velocity_rad_s(), 0.0, 0.05);  // bit 4 fell: the drive stopped
  EXPECT_LT(e->measurement.elapsed_s, 0.4 + 0.5);
  // Still refused afterwards, and a stop during a homing ends it too.
  move(1, {profiles::plan_move(profiles::Kind::kOptimal, 1.0, 0.5).profile});
  tick();
  EXPECT_EQ(events.back().reason, Reason::kNotHomed);
}

// Seeded random homings on one drive: a random method from wherever the last one left the motor,
// interrupted at a random moment by a stop, a drive fault, or not at all; then the worker's
// switch back and, when homed, a random move. Every homing ends within its bound; an axis is
// homed exactly when its homing completed, and then its position is the emulator's less the home
// the standard defines less the offset; a home that lies beyond a limit switch is a homing
// error; the new origins are never taken for position faults or rejected feedback.
TEST_F(CycleHoming, random_methods_and_interruptions_always_end_and_home_where_the_standard_says) {
  const std::uint64_t seed = joule::testing::test_seed("CycleHoming.random");
  std::mt19937_64 rng(seed);
  const double neg = -8.0, pos = 8.0, home = 1.0, phase = 0.3, offset = 0.1;
  customise_drive = [&](vdrive::VirtualDriveConfig& vc) {
    vc.switches.negative_limit_rad = neg;
    vc.switches.positive_limit_rad = pos;
    vc.switches.home_switch_rad = home;
    vc.switches.index_phase_rad = phase;
  };
  customise_setup = [&](drives::DriveSetupConfig& dc) {
    const double inc_per_rad = (1 << 20) / kTwoPi;
    drives::HomingSetup h;
    h.speed_search = static_cast<std::uint32_t>(6.0 * inc_per_rad);
    h.speed_zero = static_cast<std::uint32_t>(2.0 * inc_per_rad);
    h.acceleration = static_cast<std::uint32_t>(100.0 * inc_per_rad);
    h.offset = static_cast<std::int32_t>(offset * inc_per_rad);
    dc.homing = h;
  };
  customise_axis = [](AxisSetup& a) {
    a.needs_homing = true;
    a.homing_timeout = 5000ms;
  };
  start({drives::StreamMode::kCsp});
  auto above = [&](double p) { return phase + (std::floor((p - phase) / kTwoPi) + 1.0) * kTwoPi; };
  auto below = [&](double p) { return phase + std::ceil((p - phase) / kTwoPi - 1.0) * kTwoPi; };
  const int methods[] = {1, 2, 3, 4, 17, 18, 19, 20, 33, 34, 35, 37};
  int completed = 0, interrupted = 0, errors = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int method = methods[std::uniform_int_distribution<int>(0, 11)(rng)];
    const int interrupt = std::uniform_int_distribution<int>(0, 2)(rng);  // 0 none, 1 stop, 2 fault
    const std::size_t at_tick = ticks + std::uniform_int_distribution<std::size_t>(5, 400)(rng);
    const double start_rad = nodes[0].drive->motor().position_rad();
    SCOPED_TRACE("seed " + std::to_string(seed) + " trial " + std::to_string(trial) + " method " +
                 std::to_string(method) + " interrupt " + std::to_string(interrupt) + " from " +
                 std::to_string(start_rad));
    const double expected = method == 1                    ? above(neg)
                            : method == 2                  ? below(pos)
                            : method == 3                  ? below(home)
                            : method == 4                  ? above(home)
                            : method == 17                 ? neg
                            : method == 18                 ? pos
                            : method == 19 || method == 20 ? home
                            : method == 33                 ? below(start_rad)
                            : method == 34                 ? above(start_rad)
                                                           : start_rad;
    const auto m = static_cast<std::uint8_t>(static_cast<std::int8_t>(method));
    ASSERT_FALSE(nodes[0].drive->dictionary().write(drives::od::kHomingMethod, 0, std::span(&m, 1)));
    events.clear();
    set_mode(drives::Mode::kHoming);
    command(Command::Type::kHome, 1);
    bool interrupted_now = false;
    ASSERT_TRUE(run_until(
        [&] {
          if (!interrupted_now && interrupt != 0 && ticks >= at_tick && homing_end() == nullptr) {
            interrupted_now = true;
            if (interrupt == 1) {
              command(Command::Type::kStop, 1);
            } else {
              const std::array<std::uint8_t, 2> code{0x10, 0x23};  // 0x2310: a current fault
              EXPECT_FALSE(nodes[0].drive->dictionary().write(0x2100, 3, code));
            }
          }
          return homing_end() != nullptr;
        },
        8s));
    const Event e = *homing_end();
    set_mode(drives::Mode::kCyclicSynchronousPosition);
    command(Command::Type::kHomeDone, 1);
    run_until([] { return false; }, 20ms);
    EXPECT_EQ(count(Event::Type::kPositionJump), 0U);
    EXPECT_EQ(count(Event::Type::kFeedbackRejected), 0U);
    for (const Event& r : events) {
      if (r.type == Event::Type::kFeedbackRejected) ADD_FAILURE() << drives::to_string(r.feedback_fault);
    }
    EXPECT_EQ(cycle->status().axes[0].homed, e.result == MoveResult::kCompleted);
    EXPECT_TRUE(std::isfinite(e.measurement.final_position_rad));
    if (e.result == MoveResult::kCompleted) {
      ++completed;
      if (method == 33 || method == 34) {
        EXPECT_TRUE(expected > neg && expected < pos);  // else a homing error
      }
      EXPECT_NEAR(cycle->status().axes[0].position_rad, nodes[0].drive->motor().position_rad() - expected - offset,
                  1e-5);
      // A move in the new coordinates, inside the switches.
      const double now_rad = cycle->status().axes[0].position_rad;
      const double target = std::clamp(now_rad + std::uniform_real_distribution<double>(-3, 3)(rng),
                                       neg + 1.0 - expected - offset, pos - 1.0 - expected - offset);
      const std::uint32_t id = move(1, {profiles::plan_move(profiles::Kind::kOptimal, target - now_rad, 0.6).profile});
      ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
      EXPECT_EQ(finished(id, 0)->result, MoveResult::kCompleted);
      EXPECT_NEAR(cycle->status().axes[0].position_rad, target, 3e-3);
    } else if (e.reason == Reason::kHomingError) {
      ++errors;
      EXPECT_TRUE(expected <= neg || expected >= pos) << "a homing error where the home lies inside the switches";
    } else {
      ++interrupted;
      EXPECT_NE(interrupt, 0) << to_string(e.reason);
      EXPECT_TRUE(e.reason == Reason::kStopCommand || e.reason == Reason::kDriveFault) << to_string(e.reason);
    }
    // Back to Operation Enabled after a fault, at rest after a stop.
    if (cycle->status().axes[0].state != drives::State::kOperationEnabled) {
      command(Command::Type::kFaultReset, 1);
      ASSERT_TRUE(run_until(
          [&] {
            return cycle->status().axes[0].state == drives::State::kOperationEnabled &&
                   cycle->status().axes[0].enable == drives::EnableStatus::kEnabled;
          },
          3s));
    }
    run_until([&] { return std::abs(nodes[0].drive->motor().velocity_rad_s()) < 1e-3; }, 2s);
    run_until([] { return false; }, 20ms);
  }
  std::printf("random homings: %d completed, %d interrupted, %d homing errors\n", completed, interrupted, errors);
  EXPECT_GT(completed, 10);
  EXPECT_GT(interrupted, 3);
}

}  // namespace
}  // namespace joule::daemon::testing
