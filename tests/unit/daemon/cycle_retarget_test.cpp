// SPDX-License-Identifier: Apache-2.0
// Retargets (issue 27): a move with `replace` takes over a moving axis in the cycle it reaches,
// planned from the reference state of that cycle. Against joule-vdrive on a loopback bus, SYNC by
// SYNC: the reference stays continuous in position, velocity and acceleration with its jerk
// within the limit, the replaced move's record ends `replaced` with what it cost, a retarget every
// cycle for 2 s keeps the energy account against the drive's truth, and one that cannot be done
// from the state it meets is refused while the running move goes on.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "cycle_harness.hpp"
#include "joule/profiles/from_state.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::CycleTest;

const profiles::Limits kLimits{200.0, 4000.0, 200000.0};

class Retarget : public CycleTest {
 protected:
  struct Reference {
    double p, v, a;
  };
  std::vector<Reference> refs;  // the reference of every tick, as the cycle published it

  void step() {
    tick();
    const AxisStatus& s = cycle->status().axes[0];
    refs.push_back({s.reference_rad, s.reference_velocity_rad_s, s.reference_acceleration_rad_s2});
  }
  std::uint32_t retarget(double target_rad, double duration_s, std::uint32_t id) {
    Command c;
    c.type = Command::Type::kMove;
    c.move_id = id;
    c.axes = 1;
    c.replace = true;
    c.duration_s = duration_s;
    c.target_rad[0] = target_rad;
    c.limits[0] = kLimits;
    EXPECT_TRUE(cycle->submit(c));
    return id;
  }
  const Event* refused(std::uint32_t id) const {
    for (const Event& e : events) {
      if (e.type == Event::Type::kMoveRefused && e.move_id == id) return &e;
    }
    return nullptr;
  }
  // The largest change of acceleration per period over the reference (a jerk, rad/s³), and the
  // largest velocity step beyond what that acceleration explains.
  double worst_jerk() const {
    double worst = 0.0;
    const double h = std::chrono::duration<double>(kPeriod).count();
    for (std::size_t k = 1; k < refs.size(); ++k) worst = std::max(worst, std::abs(refs[k].a - refs[k - 1].a) / h);
    return worst;
  }
  double worst_velocity_gap() const {
    double worst = 0.0;
    const double h = std::chrono::duration<double>(kPeriod).count();
    for (std::size_t k = 1; k < refs.size(); ++k) {
      // The velocity changes by the mean of the two accelerations over a period (within a jerk).
      const double expected = 0.5 * (refs[k].a + refs[k - 1].a) * h;
      const double gap = std::abs(refs[k].v - refs[k - 1].v - expected);
      if (gap > worst && gap > 1.0)
        std::printf("tick %zu: v %.4f -> %.4f, a %.1f -> %.1f, p %.5f -> %.5f\n", k, refs[k - 1].v, refs[k].v,
                    refs[k - 1].a, refs[k].a, refs[k - 1].p, refs[k].p);
      worst = std::max(worst, gap);
    }
    return worst;
  }
};

TEST_F(Retarget, takes_over_a_moving_axis_in_the_next_cycle_continuously_and_ends_the_old_move_replaced) {
  start({drives::StreamMode::kCsp}, kLimits);
  const double start_rad = cycle->status().axes[0].reference_rad;
  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kOptimal, 30.0, 0.4, kLimits, {});
  const std::uint32_t first = move(1, {plan.profile});
  for (int k = 0; k < 80; ++k) step();  // into the move, near its top speed
  const Reference before = refs.back();
  ASSERT_GT(std::abs(before.v), 50.0) << "not moving yet";
  const std::uint32_t second = retarget(start_rad + 10.0, 0.5, 1000);
  step();
  // The next cycle already follows the new plan: at the old one's state, but decelerating to the
  // new target (the old plan accelerated on, near its middle).
  const profiles::State old_next =
      plan.profile.at(std::chrono::duration<double>(kPeriod).count() * 80.0);  // what the old plan would have sent
  EXPECT_NEAR(refs.back().p, start_rad + old_next.position, 1e-9);
  EXPECT_NEAR(refs.back().v, old_next.velocity, 1e-9);
  EXPECT_NEAR(refs.back().a, old_next.acceleration, 1e-9);
  step();
  const profiles::State old_after = plan.profile.at(std::chrono::duration<double>(kPeriod).count() * 81.0);
  EXPECT_LT(refs.back().v, old_after.velocity - 1e-3) << "the second cycle still follows the old plan";

  ASSERT_TRUE(run_until([&] { return finished(second, 0) != nullptr; }, 3s));
  const Event& old_end = *finished(first, 0);
  EXPECT_EQ(old_end.result, MoveResult::kReplaced);
  EXPECT_EQ(old_end.reason, Reason::kReplaced);
  EXPECT_GT(old_end.measurement.copper_j, 0.0);
  EXPECT_GT(old_end.measurement.intervals, 70U);
  const Event& end = *finished(second, 0);
  EXPECT_EQ(end.result, MoveResult::kCompleted) << to_string(end.reason);
  EXPECT_TRUE(end.measurement.settled);
  EXPECT_NEAR(end.measurement.final_position_rad, start_rad + 10.0, 2e-3);
  std::printf("worst jerk %.0f rad/s³ (limit %.0f), worst velocity gap %.2e rad/s\n", worst_jerk(), kLimits.jerk,
              worst_velocity_gap());
  EXPECT_LE(worst_jerk(), kLimits.jerk * (1.0 + 1e-6));
  EXPECT_LE(worst_velocity_gap(), kLimits.jerk * 1e-6);
}

class EveryCycle : public Retarget, public ::testing::WithParamInterface<std::tuple<drives::StreamMode, bool>> {};

TEST_P(EveryCycle, for_two_seconds_keeps_the_jerk_within_the_limit_and_the_energy_against_the_truth) {
  const auto [mode, mean] = GetParam();
  use_current_mean = mean;
  start({mode}, kLimits);
  const double start_rad = cycle->status().axes[0].reference_rad;
  const double before = nodes[0].drive->motor().energy().copper_j;
  std::mt19937 rng(static_cast<unsigned>(joule::testing::test_seed("Retarget.every_cycle")));
  std::uniform_real_distribution<double> wander(-0.3, 0.3), jump(-15.0, 15.0), duration(0.05, 0.8);
  // A target that wanders as an operator's joystick would, and jumps every 50 cycles, each
  // replanned from where the axis is to arrive in 0.05-0.8 s (the short ones often refused).
  double target = start_rad;
  std::uint32_t id = 2000, last = 0;
  std::size_t refusals = 0;
  for (int k = 0; k < 1000; ++k) {
    target = std::clamp(target + (k % 50 == 49 ? jump(rng) : wander(rng)), start_rad - 20.0, start_rad + 20.0);
    last = retarget(target, duration(rng), ++id);
    step();
    if (refused(last) != nullptr) ++refusals;
  }
  // To rest, every cycle's reference recorded (the last retarget may have been refused: the one
  // before it then ends the run).
  for (int k = 0; k < 1500 && cycle->status().axes[0].phase != Phase::kHolding; ++k) step();
  ASSERT_EQ(cycle->status().axes[0].phase, Phase::kHolding);
  for (int k = 0; k < 20; ++k) step();
  // Every record's copper, summed, against the drive's truth over the same time.
  double measured = 0.0, bound = 0.0;
  std::size_t replaced = 0, completed = 0;
  for (const Event& e : events) {
    if (e.type != Event::Type::kMoveFinished) continue;
    measured += e.measurement.copper_j;
    bound += e.measurement.copper_uncertainty_j;
    replaced += e.result == MoveResult::kReplaced;
    completed += e.result == MoveResult::kCompleted;
  }
  const double truth = nodes[0].drive->motor().energy().copper_j - before;
  std::printf(
      "%s%s: %zu replaced, %zu completed, %zu refused; copper %.5f J measured (±%.2f %%), %.5f J true "
      "(%+.2f %%); worst jerk %.0f rad/s³\n",
      mode == drives::StreamMode::kCsp ? "csp" : "csv", mean ? " with the period-mean current" : "", replaced,
      completed, refusals, measured, bound / truth * 100, truth, (measured / truth - 1) * 100, worst_jerk());
  EXPECT_GT(replaced, 500U);
  EXPECT_EQ(replaced + refusals, 999U + (refused(last) != nullptr ? 1U : 0U));
  EXPECT_EQ(completed, refused(last) != nullptr ? 0U : 1U);
  EXPECT_LE(worst_jerk(), kLimits.jerk * (1.0 + 1e-6));
  EXPECT_LE(worst_velocity_gap(), kLimits.jerk * 1e-6);
  // With the period's mean current within 1 %; from the samples alone within their own bound.
  EXPECT_NEAR(measured, truth, mean ? 0.01 * truth : bound);
  for (const Event& e : events) EXPECT_NE(e.type, Event::Type::kDriveFault);
}

INSTANTIATE_TEST_SUITE_P(Modes, EveryCycle,
                         ::testing::Combine(::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv),
                                            ::testing::Bool()),
                         [](const auto& param_info) {
                           return std::string(std::get<0>(param_info.param) == drives::StreamMode::kCsp ? "csp"
                                                                                                        : "csv") +
                                  (std::get<1>(param_info.param) ? "_with_mean" : "_samples");
                         });

TEST_F(Retarget, one_that_cannot_reach_its_target_in_time_is_refused_and_the_running_move_goes_on) {
  start({drives::StreamMode::kCsp}, kLimits);
  const double start_rad = cycle->status().axes[0].reference_rad;
  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kOptimal, 30.0, 0.4, kLimits, {});
  const std::uint32_t first = move(1, {plan.profile});
  for (int k = 0; k < 80; ++k) step();
  // At ~110 rad/s, 20 ms cannot bring it to rest anywhere.
  const std::uint32_t second = retarget(start_rad + 5.0, 0.02, 3000);
  step();
  ASSERT_NE(refused(second), nullptr);
  EXPECT_EQ(refused(second)->reason, Reason::kInfeasible);
  ASSERT_TRUE(run_until([&] { return finished(first, 0) != nullptr; }, 3s));
  EXPECT_EQ(finished(first, 0)->result, MoveResult::kCompleted);
  EXPECT_NEAR(finished(first, 0)->measurement.final_position_rad, start_rad + 30.0, 2e-3);
}

TEST_F(Retarget, of_an_axis_at_rest_is_a_move_from_rest_and_a_stopping_axis_is_not_taken_over) {
  start({drives::StreamMode::kCsv}, kLimits);
  const double start_rad = cycle->status().axes[0].reference_rad;
  const std::uint32_t a = retarget(start_rad + 8.0, 0.3, 4000);
  ASSERT_TRUE(run_until([&] { return finished(a, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(a, 0)->result, MoveResult::kCompleted);
  EXPECT_NEAR(finished(a, 0)->measurement.final_position_rad, start_rad + 8.0, 2e-3);

  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kOptimal, -8.0, 0.4, kLimits, {});
  const std::uint32_t b = move(1, {plan.profile});
  for (int k = 0; k < 60; ++k) step();
  command(Command::Type::kStop, 1);
  step();
  const std::uint32_t c = retarget(start_rad + 8.0, 0.5, 4001);
  step();
  ASSERT_NE(refused(c), nullptr);
  EXPECT_EQ(refused(c)->reason, Reason::kBusy);
  ASSERT_TRUE(run_until([&] { return finished(b, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(b, 0)->result, MoveResult::kStopped);
}

// Velocity commands (issue 27): a 50 Hz client, then silence.
class Jog : public Retarget {
 protected:
  void velocity(double v, std::uint32_t id, std::chrono::milliseconds timeout = 500ms) {
    Command c;
    c.type = Command::Type::kVelocity;
    c.move_id = id;
    c.axes = 1;
    c.velocity_rad_s[0] = v;
    c.timeout = timeout;
    ASSERT_TRUE(cycle->submit(c));
  }
};

TEST_F(Jog, follows_50_hz_velocity_commands_and_ramps_to_rest_within_the_timeout_when_they_stop) {
  use_current_mean = true;
  start({drives::StreamMode::kCsv}, kLimits);
  const double before = nodes[0].drive->motor().energy().copper_j;
  std::uint32_t id = 5000;
  // 2 s of commands every 20 ms: 30 rad/s, then -20 rad/s from 1 s on.
  for (int k = 0; k < 1000; ++k) {
    if (k % 10 == 0) velocity(k < 500 ? 30.0 : -20.0, ++id);
    step();
    if (k == 450) {
      EXPECT_NEAR(refs.back().v, 30.0, 1e-9) << "not at the commanded velocity after 0.9 s";
    }
  }
  EXPECT_NEAR(refs.back().v, -20.0, 1e-9);
  EXPECT_EQ(count(Event::Type::kJogStarted), 1U);
  // Silent from here: the watchdog (500 ms after the last command, 20 ms ago) then the ramp.
  const std::size_t silent_from = refs.size();
  for (int k = 0; k < 1000 && cycle->status().axes[0].phase != Phase::kHolding; ++k) step();
  ASSERT_EQ(cycle->status().axes[0].phase, Phase::kHolding);
  const double stopped_after_s = static_cast<double>(refs.size() - silent_from) * 0.002;
  // 20 rad/s at the jog pace (half of 4000 rad/s²) takes 10 ms, plus the jerk ramps.
  std::printf("at rest %.3f s after the commands stopped\n", stopped_after_s);
  EXPECT_GT(stopped_after_s, 0.45);
  EXPECT_LT(stopped_after_s, 0.48 + 0.02 + 0.01);
  EXPECT_LE(worst_jerk(), kLimits.jerk * (1.0 + 1e-6));
  const Event* end = nullptr;
  for (const Event& e : events) {
    if (e.type == Event::Type::kMoveFinished) end = &e;
  }
  ASSERT_NE(end, nullptr);
  EXPECT_EQ(end->move_id, 5001U);  // one record, under the first command's id
  EXPECT_EQ(end->result, MoveResult::kStopped);
  EXPECT_EQ(end->reason, Reason::kVelocityTimeout);
  EXPECT_EQ(count(Event::Type::kMoveFinished), 1U);
  for (int k = 0; k < 20; ++k) step();
  const double truth = nodes[0].drive->motor().energy().copper_j - before;
  std::printf("jog copper %.5f J measured, %.5f J true (%+.2f %%)\n", end->measurement.copper_j, truth,
              (end->measurement.copper_j / truth - 1) * 100);
  EXPECT_NEAR(end->measurement.copper_j, truth, 0.01 * truth);
}

TEST_F(Jog, a_retarget_replaces_a_jog_and_a_jog_replaces_a_move) {
  start({drives::StreamMode::kCsp}, kLimits);
  const double start_rad = cycle->status().axes[0].reference_rad;
  velocity(150.0, 6000);
  for (int k = 0; k < 40; ++k) step();
  const std::uint32_t move = retarget(start_rad + 1.0, 0.5, 6001);
  step();
  ASSERT_NE(finished(6000, 0), nullptr);
  EXPECT_EQ(finished(6000, 0)->result, MoveResult::kReplaced);
  for (int k = 0; k < 30; ++k) step();
  velocity(-10.0, 6002);  // a jog replaces the move
  step();
  ASSERT_NE(finished(move, 0), nullptr);
  EXPECT_EQ(finished(move, 0)->result, MoveResult::kReplaced);
  EXPECT_EQ(count(Event::Type::kJogStarted), 2U);
  command(Command::Type::kStop, 1);
  for (int k = 0; k < 200 && cycle->status().axes[0].phase != Phase::kHolding; ++k) step();
  ASSERT_NE(finished(6002, 0), nullptr);
  EXPECT_EQ(finished(6002, 0)->result, MoveResult::kStopped);
  EXPECT_EQ(finished(6002, 0)->reason, Reason::kStopCommand);
  EXPECT_LE(worst_jerk(), kLimits.jerk * (1.0 + 1e-6));
}

class JogLimit : public Retarget, public ::testing::WithParamInterface<double> {};

TEST_P(JogLimit, a_jog_toward_a_position_limit_rests_before_it) {
  const double v = GetParam();
  customise_axis = [&](AxisSetup& a) {
    a.position_max_rad = 10.0;
    a.position_min_rad = -10.0;
  };
  start({drives::StreamMode::kCsp}, kLimits);
  Command c;
  c.type = Command::Type::kVelocity;
  c.move_id = 7000;
  c.axes = 1;
  c.velocity_rad_s[0] = v;
  c.timeout = 60000ms;
  ASSERT_TRUE(cycle->submit(c));
  step();
  for (int k = 0; k < 3000 && cycle->status().axes[0].phase != Phase::kHolding; ++k) step();
  ASSERT_NE(finished(7000, 0), nullptr);
  EXPECT_EQ(finished(7000, 0)->reason, Reason::kPositionLimit);
  double extreme = 0.0;
  for (const Reference& r : refs) extreme = v > 0 ? std::max(extreme, r.p) : std::min(extreme, r.p);
  std::printf("at %g rad/s: the reference went to %.4f rad (limit %s10)\n", v, extreme, v > 0 ? "+" : "-");
  EXPECT_LE(std::abs(extreme), 10.0);
  EXPECT_GT(std::abs(extreme), 5.0);  // not absurdly early
  EXPECT_LE(worst_jerk(), kLimits.jerk * (1.0 + 1e-6));
}

INSTANTIATE_TEST_SUITE_P(Speeds, JogLimit, ::testing::Values(200.0, -150.0, 40.0, -5.0));

}  // namespace
}  // namespace joule::daemon
