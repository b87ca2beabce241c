// SPDX-License-Identifier: Apache-2.0
// jouled's move planner: every number a client sends is bounded and checked before anything
// moves (durations, deadlines, targets, limits), refusals say why, and no plan carries a value
// that is not finite. Seeded random requests over wide ranges, the seed printed.
#include "joule/daemon/planner.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>

#include "seed.hpp"

namespace joule::daemon {
namespace {

using ::testing::HasSubstr;

config::Config one_axis() {
  config::Config c;
  config::AxisConfig a;
  a.name = "lift";
  a.node = 2;
  a.encoder_increments = 1 << 20;
  a.motor.model.inertia_kg_m2 = 1e-4;
  a.motor.model.resistance_ohm = 1.0;
  a.motor.model.torque_constant_nm_a = 0.1;
  a.motor.model.standby_power_w = 0.5;
  a.limits.motion = profiles::Limits{150, 3000, profiles::Limits::kNone};
  c.axes.push_back(a);
  return c;
}

Status ready() {
  Status s;
  s.axis_count = 1;
  s.axes[0].state = drives::State::kOperationEnabled;
  s.axes[0].enable = drives::EnableStatus::kEnabled;
  return s;
}

MoveRequest to(double target, std::optional<double> duration) {
  MoveRequest r;
  r.targets.push_back({"lift", target});
  r.duration_s = duration;
  return r;
}

std::string refusal(const config::Config& c, const MoveRequest& r) {
  try {
    plan_move(c, ready(), r);
  } catch (const MoveRefused& e) {
    return e.what();
  }
  return "(planned)";
}

std::string refusal_from(const config::Config& c, const Status& s, const MoveRequest& r) {
  try {
    plan_move(c, s, r);
  } catch (const MoveRefused& e) {
    return e.what();
  }
  return "(planned)";
}

TEST(Planner, durations_deadlines_and_targets_are_bounded) {
  const config::Config c = one_axis();
  EXPECT_EQ(refusal(c, to(1.0, 1.0)), "(planned)");
  EXPECT_THAT(refusal(c, to(1.0, 1e308)), HasSubstr("above limits.max_duration_s = 300 s"));
  EXPECT_THAT(refusal(c, to(1.0, std::numeric_limits<double>::quiet_NaN())), HasSubstr("outside 0 < duration"));
  EXPECT_THAT(refusal(c, to(1.0, std::numeric_limits<double>::infinity())), HasSubstr("duration"));
  EXPECT_THAT(refusal(c, to(1.0, -1.0)), HasSubstr("outside 0 < duration"));
  MoveRequest late = to(1.0, std::nullopt);
  late.deadline_s = 1e9;
  EXPECT_THAT(refusal(c, late), HasSubstr("deadline = 1e+09 s is above limits.max_duration_s"));
  EXPECT_THAT(refusal(c, to(1e12, 1.0)), HasSubstr("does not fit the drive's 32-bit position"));
  EXPECT_THAT(refusal(c, to(std::numeric_limits<double>::quiet_NaN(), 1.0)), HasSubstr("not a number"));
  // An energy-optimal duration longer than the bound (a tiny standby power: the optimum is slow).
  config::Config slow = one_axis();
  slow.axes[0].motor.model.standby_power_w = 1e-9;
  slow.axes[0].limits.max_duration_s = 2.0;
  EXPECT_THAT(refusal(slow, to(1.0, std::nullopt)), HasSubstr("is above limits.max_duration_s = 2 s"));
}

// Waypoints: each target bounded as the end is (32 bits, position limits), and the path between
// them too (a cubic swings past a waypoint next to a limit); the times checked.
TEST(Planner, waypoints_and_the_path_between_them_are_bounded) {
  config::Config c = one_axis();
  c.axes[0].limits.position_min_rad = -1.0;
  c.axes[0].limits.position_max_rad = 10.0;
  auto through = [](std::vector<std::pair<double, double>> points) {
    MoveRequest r;
    for (const auto& [at, rad] : points) r.waypoints.push_back({at, {{"lift", rad}}});
    r.targets = r.waypoints.back().targets;
    return r;
  };
  EXPECT_EQ(refusal(c, through({{0.5, 5.0}, {1.0, 0.0}})), "(planned)");
  EXPECT_THAT(refusal(c, through({{0.5, 9.99}, {2.0, 0.0}})), HasSubstr("between the waypoints the path reaches"));
  EXPECT_THAT(refusal(c, through({{0.5, 20.0}, {1.0, 0.0}})), HasSubstr("waypoint 1 at 20 rad is outside"));
  config::Config wide = one_axis();
  EXPECT_THAT(refusal(wide, through({{0.5, 1e12}, {1.0, 0.0}})), HasSubstr("does not fit the drive's 32-bit"));
  EXPECT_THAT(refusal(wide, through({{0.5, std::nan("")}, {1.0, 0.0}})), HasSubstr("32-bit"));
  EXPECT_THAT(refusal(c, through({{1.0, 1.0}, {0.5, 0.0}})), HasSubstr("must increase"));
  EXPECT_THAT(refusal(c, through({{0.5, 1.0}, {1e9, 0.0}})), HasSubstr("above limits.max_duration_s"));
  MoveRequest both = through({{0.5, 1.0}, {1.0, 0.0}});
  both.duration_s = 2.0;
  EXPECT_THAT(refusal(c, both), HasSubstr("is not the last waypoint's time"));
}

// Waypoints without times and an auto duration: the end of least energy (copper, friction and
// the standby power), no less than the shortest that fits the limits, within the deadline.
TEST(Planner, waypoints_without_times_find_their_energy_optimal_end) {
  config::Config c = one_axis();  // standby 0.5 W
  c.axes[0].limits.motion.jerk = 20000.0;
  MoveRequest r;
  for (const double rad : {4.0, -2.0, 3.0}) r.waypoints.push_back({std::nullopt, {{"lift", rad}}});
  r.targets = r.waypoints.back().targets;
  const PlannedMove best = plan_move(c, ready(), r);
  ASSERT_EQ(best.axes.size(), 1U);
  EXPECT_EQ(best.axes[0].timing, "waypoints");
  EXPECT_NEAR(best.axes[0].plan.profile.duration(), best.duration_s, 1e-9);
  const profiles::Motor motor = axis_motor(c.axes[0]);
  auto energy_at = [&](double end) {
    MoveRequest x = r;
    x.duration_s = end;
    const PlannedMove m = plan_move(c, ready(), x);
    return profiles::energy(m.axes[0].plan.profile, motor).total_j();
  };
  const double e = profiles::energy(best.axes[0].plan.profile, motor).total_j();
  std::printf("through 3 waypoints at auto: %.4f s, %.6f J (at 0.9x %.6f J, at 1.1x %.6f J)\n", best.duration_s, e,
              energy_at(0.9 * best.duration_s), energy_at(1.1 * best.duration_s));
  EXPECT_NEAR(energy_at(best.duration_s), e, 1e-6 * e);
  EXPECT_LT(e, energy_at(0.9 * best.duration_s));
  EXPECT_LT(e, energy_at(1.1 * best.duration_s));
  // A deadline shorter than the optimum binds; one shorter than any fit is refused.
  MoveRequest due = r;
  due.deadline_s = 0.8 * best.duration_s;
  const PlannedMove bound = plan_move(c, ready(), due);
  EXPECT_TRUE(bound.deadline_bound);
  EXPECT_NEAR(bound.duration_s, *due.deadline_s, 1e-3 * *due.deadline_s);
  due.deadline_s = 0.01;
  EXPECT_THAT(refusal(c, due), HasSubstr("too short for the waypoints"));
  // Without fixed losses there is no optimum: a duration or a deadline is needed.
  config::Config lossless = c;
  lossless.axes[0].motor.model.standby_power_w = 0.0;
  EXPECT_THAT(refusal(lossless, r), HasSubstr("no fixed losses"));
  // The search is bounded: up to 8 waypoints.
  MoveRequest many;
  for (int i = 0; i < 9; ++i) many.waypoints.push_back({std::nullopt, {{"lift", 0.1 * i}}});
  many.targets = many.waypoints.back().targets;
  EXPECT_THAT(refusal(c, many), HasSubstr("up to 8 waypoints, not 9; give a duration"));
  // With times, a deadline has nothing to bound.
  MoveRequest timed;
  timed.waypoints = {{0.5, {{"lift", 1.0}}}, {1.0, {{"lift", 0.0}}}};
  timed.targets = timed.waypoints.back().targets;
  timed.deadline_s = 2.0;
  EXPECT_THAT(refusal(c, timed), HasSubstr("a deadline goes with waypoints without times"));
}

TEST(Planner, a_requested_limit_looser_than_the_axis_is_named_and_the_axis_applies) {
  const config::Config c = one_axis();  // 150 rad/s, 3000 rad/s², no jerk limit
  MoveRequest r = to(1.0, 1.0);
  r.limits.velocity = 500;
  r.limits.acceleration = 1000;  // tighter: applies, no word
  const PlannedMove m = plan_move(c, ready(), r);
  ASSERT_EQ(m.axes.size(), 1U);
  EXPECT_THAT(m.axes[0].looser_limits,
              ::testing::ElementsAre("velocity 500 rad/s is looser than the axis's 150 rad/s, which applies"));
  EXPECT_LE(m.axes[0].plan.profile.peak_velocity(), 150.0 + 1e-9);
  MoveRequest tight = to(1.0, 1.0);
  tight.limits.jerk = 5000;  // the axis has none: any jerk limit tightens
  EXPECT_TRUE(plan_move(c, ready(), tight).axes[0].looser_limits.empty());
}

TEST(Planner, random_requests_are_planned_finite_or_refused_with_a_reason) {
  const std::uint64_t seed = joule::testing::test_seed("planner_random");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> exponent(-12, 12), unit(0, 1);
  auto wild = [&] {
    const double v = std::pow(10.0, exponent(rng)) * (unit(rng) < 0.3 ? -1 : 1);
    const double pick = unit(rng);
    return pick < 0.02   ? std::numeric_limits<double>::quiet_NaN()
           : pick < 0.04 ? std::numeric_limits<double>::infinity()
                         : v;
  };
  const config::Config c = one_axis();
  int planned = 0, refused = 0;
  for (int i = 0; i < 3000; ++i) {
    MoveRequest r = to(wild(), unit(rng) < 0.2 ? std::nullopt : std::optional<double>(wild()));
    if (!r.duration_s && unit(rng) < 0.5) r.deadline_s = std::abs(wild());
    if (unit(rng) < 0.3) r.limits.velocity = wild();
    try {
      const PlannedMove p = plan_move(c, ready(), r);
      ++planned;
      ASSERT_TRUE(std::isfinite(p.duration_s) && p.duration_s > 0 && p.duration_s <= 300)
          << "seed " << seed << " case " << i;
      for (const PlannedAxis& a : p.axes) {
        ASSERT_TRUE(std::isfinite(a.predicted.copper_j) && std::isfinite(a.predicted.electrical_j) &&
                    std::isfinite(a.peak_current_a) && std::isfinite(a.target_rad))
            << "seed " << seed << " case " << i;
      }
    } catch (const MoveRefused& e) {
      ++refused;
      ASSERT_GT(std::string(e.what()).size(), 10U) << "seed " << seed << " case " << i;
    }
  }
  std::printf("%d planned, %d refused\n", planned, refused);
  EXPECT_GT(planned, 10);
}

// Retargets (issue 27): planned from the axis's reference state, refused below the shortest
// duration from that state (which the refusal names), and `auto` at the least energy with the
// axis's standby power.
Status moving(double position_rad, double velocity_rad_s, double acceleration_rad_s2) {
  Status s = ready();
  s.axes[0].phase = Phase::kMoving;
  s.axes[0].move_id = 1;
  s.axes[0].reference_rad = position_rad;
  s.axes[0].reference_velocity_rad_s = velocity_rad_s;
  s.axes[0].reference_acceleration_rad_s2 = acceleration_rad_s2;
  return s;
}

TEST(Planner, a_retarget_plans_from_the_moving_state_and_refuses_below_its_shortest_duration) {
  const config::Config c = one_axis();
  MoveRequest r = to(0.0, 0.5);
  r.replace = true;
  const PlannedMove p = plan_move(c, moving(5.0, 100.0, 0.0), r);
  ASSERT_EQ(p.axes.size(), 1U);
  EXPECT_TRUE(p.replace);
  EXPECT_EQ(p.axes[0].timing, "from-state");
  EXPECT_DOUBLE_EQ(p.axes[0].start_rad, 5.0);
  EXPECT_DOUBLE_EQ(p.axes[0].start_velocity_rad_s, 100.0);
  const profiles::Profile& prof = p.axes[0].plan.profile;
  EXPECT_NEAR(prof.at(0.0).velocity, 100.0, 1e-9);
  EXPECT_NEAR(prof.theta(), -5.0, 1e-9);
  EXPECT_NEAR(prof.at(prof.duration()).velocity, 0.0, 1e-9);
  const Command cmd = move_command(p, 9);
  EXPECT_TRUE(cmd.replace);
  EXPECT_DOUBLE_EQ(cmd.duration_s, 0.5);
  EXPECT_DOUBLE_EQ(cmd.target_rad[0], 0.0);
  EXPECT_DOUBLE_EQ(cmd.limits[0].velocity, 150.0);

  // At 100 rad/s and 3000 rad/s², stopping alone takes 33 ms: 20 ms is refused with the shortest.
  r.duration_s = 0.02;
  try {
    plan_move(c, moving(5.0, 100.0, 0.0), r);
    FAIL() << "planned below the shortest duration";
  } catch (const MoveRefused& e) {
    ASSERT_TRUE(e.minimum_duration_s());
    EXPECT_GT(*e.minimum_duration_s(), 0.02);
    EXPECT_THAT(e.what(), HasSubstr("the shortest that does is"));
    r.duration_s = *e.minimum_duration_s() * (1 + 1e-6);
    EXPECT_NO_THROW(plan_move(c, moving(5.0, 100.0, 0.0), r));
  }

  // auto: the least electrical plus standby energy (0.5 W): cheaper than both a shorter and a
  // longer duration.
  r.duration_s.reset();
  const PlannedMove a = plan_move(c, moving(5.0, 100.0, 0.0), r);
  auto total = [&](double T) {
    MoveRequest q = r;
    q.duration_s = T;
    const PlannedMove m = plan_move(c, moving(5.0, 100.0, 0.0), q);
    return m.axes[0].predicted.total_j();
  };
  EXPECT_LT(a.axes[0].predicted.total_j(), total(a.duration_s * 0.8));
  EXPECT_LT(a.axes[0].predicted.total_j(), total(a.duration_s * 1.25));

  // Kinds that start at rest, explicit timing and axes that are not moving a move's way.
  r.duration_s = 0.5;
  r.kind = profiles::Kind::kTrapezoid;
  EXPECT_THAT(refusal_from(c, moving(5.0, 100.0, 0.0), r), HasSubstr("cannot start from a moving state"));
  r.kind.reset();
  Status stopping = moving(5.0, 100.0, 0.0);
  stopping.axes[0].phase = Phase::kStopping;
  EXPECT_THAT(refusal_from(c, stopping, r), HasSubstr("a retarget takes over a move, not a stopping"));
  r.replace = false;
  EXPECT_THAT(refusal_from(c, moving(5.0, 100.0, 0.0), r), HasSubstr("\"replace\": true takes it over"));
}

// mode pp: the trapezoid at the kind's energy-optimal timing, handed over in the drive's integers
// (0x6081 rounded, the acceleration then chosen so that it still covers θ in T); what a PP drive
// cannot run is refused with why.
// mode pp, an S-curve on the drive's jerk-limited ramp: the velocity, acceleration and profile
// jerk in the drive's integers end the move in its planned time, over seeded random moves, the
// s-curve and the quadratic spline (its S-curve without a constant acceleration), with and
// without a jerk limit; a drive without a profile jerk refuses them with why.
TEST(Planner, a_pp_s_curve_gets_the_drives_integers_that_end_it_in_the_planned_time) {
  const unsigned seed = 20261225;
  std::printf("seed %u\n", seed);
  std::mt19937 rng(seed);
  auto uni = [&rng](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  config::Config c = one_axis();
  c.axes[0].mode = drives::StreamMode::kPp;
  const double inc_per_rad = (1 << 20) / (2.0 * std::numbers::pi);
  double worst_s = 0.0;
  int planned = 0;
  for (int n = 0; n < 2000; ++n) {
    const bool spline = n % 2 == 1;
    c.axes[0].profile = spline ? profiles::Kind::kQuadraticSpline : profiles::Kind::kSCurve;
    c.axes[0].limits.motion.jerk = n % 4 < 2 ? uni(200.0, 20000.0) : profiles::Limits{}.jerk;
    const double theta = (n % 3 == 0 ? -1.0 : 1.0) * uni(0.01, 20.0), T = uni(0.2, 5.0);
    PlannedMove m;
    try {
      m = plan_move(c, ready(), to(theta, T));
    } catch (const MoveRefused&) {
      continue;  // beyond the jerk limit: the planner's refusal, tested elsewhere
    }
    SCOPED_TRACE(::testing::Message() << "move " << n << ": " << theta << " rad in " << T << " s");
    ASSERT_TRUE(m.axes[0].drive_profile);
    const PlannedAxis::DriveProfile& d = *m.axes[0].drive_profile;
    ASSERT_GT(d.jerk, 0U);
    const double v = d.velocity, a = d.acceleration, j = d.jerk;
    // The drive's ramp v/a + a/j (a² ≤ v·j: it reaches a) and the cruise θ/v − ramp ≥ 0.
    EXPECT_LE(a * a, v * j * (1 + 1e-9));
    const double ramp = v / a + a / j, cruise = std::abs(theta) * inc_per_rad / v - ramp;
    EXPECT_GE(cruise, -1e-6 * T);
    // Within the drive's integers: a small fraction of a period (slow moves have small ones).
    const double off = std::abs(std::abs(theta) * inc_per_rad / v + ramp - T);
    worst_s = std::max(worst_s, off);
    EXPECT_LE(off, 2.5e-4);
    EXPECT_DOUBLE_EQ(d.duration_s, std::abs(theta) * inc_per_rad / v + ramp);
    EXPECT_NEAR(v, m.axes[0].plan.profile.peak_velocity() * inc_per_rad, 1.0);
    ++planned;
  }
  std::printf("%d S-curves planned: the drive's integers end them within %.2g s of their plan\n", planned, worst_s);
  EXPECT_GT(planned, 1000);
  c.axes[0].profile = profiles::Kind::kSCurve;
  c.axes[0].profile_jerk_subs = 0;
  EXPECT_THAT(refusal(c, to(1.0, 1.0)), HasSubstr("its drive has no profile jerk"));
  c.axes[0].profile = profiles::Kind::kTrapezoid;
  EXPECT_EQ(plan_move(c, ready(), to(1.0, 1.0)).axes[0].drive_profile->jerk, 0U);
}

TEST(Planner, a_pp_axis_gets_the_trapezoid_in_the_drives_integers_and_refuses_what_it_cannot_run) {
  config::Config c = one_axis();
  c.axes[0].mode = drives::StreamMode::kPp;
  c.axes[0].profile = profiles::Kind::kTrapezoid;
  const PlannedMove m = plan_move(c, ready(), to(2.0, 0.8));
  ASSERT_TRUE(m.axes[0].drive_profile);
  const PlannedAxis::DriveProfile& d = *m.axes[0].drive_profile;
  const double inc_per_rad = (1 << 20) / (2.0 * std::numbers::pi);
  EXPECT_EQ(m.axes[0].plan.profile.kind(), profiles::Kind::kTrapezoid);
  EXPECT_EQ(d.velocity,
            static_cast<std::uint32_t>(std::lround(1.5 * 2.0 / 0.8 * inc_per_rad)));  // a third accelerating
  EXPECT_EQ(d.acceleration, d.deceleration);
  EXPECT_NEAR(static_cast<double>(d.acceleration), 4.5 * 2.0 / 0.64 * inc_per_rad, 2.0);
  EXPECT_NEAR(d.duration_s, 0.8, 1e-6);
  // Backwards: the same magnitudes.
  const PlannedMove back = plan_move(c, ready(), to(-2.0, 0.8));
  EXPECT_EQ(back.axes[0].drive_profile->velocity, d.velocity);
  // A slow, short move still rounds within a period's worth of time.
  const PlannedMove slow = plan_move(c, ready(), to(0.001, 5.0));
  EXPECT_NEAR(slow.axes[0].drive_profile->duration_s, 5.0, 0.01);
  EXPECT_THAT(
      refusal(c,
              [] {
                MoveRequest r = to(1.0, 1.0);
                r.kind = profiles::Kind::kOptimal;
                return r;
              }()),
      HasSubstr("runs in mode pp: its drive's own generator runs a trapezoid (0x6081, 0x6083, 0x6084) or, on its "
                "jerk-limited ramp (0x6086, 0x60A4), an s-curve or a quadratic-spline; not optimal"));
  EXPECT_THAT(refusal(c,
                      [] {
                        MoveRequest r = to(1.0, 1.0);
                        r.waypoints.push_back({0.5, {{"lift", 0.5}}});
                        r.waypoints.push_back({1.0, {{"lift", 1.0}}});
                        return r;
                      }()),
              HasSubstr("waypoints need csp or csv"));
  Status moving = ready();
  moving.axes[0].phase = Phase::kMoving;
  EXPECT_THROW(plan_move(c, moving, to(1.0, 1.0)), MoveRefused);
  MoveRequest replace = to(1.0, 1.0);
  replace.replace = true;
  EXPECT_THAT(refusal(c, replace), HasSubstr("a retarget (replace) needs csp or csv"));
  try {
    check_velocity(c, ready(), 0, 1.0);
    ADD_FAILURE() << "a velocity command to a PP axis";
  } catch (const MoveRefused& e) {
    EXPECT_THAT(e.what(), HasSubstr("takes targets, not velocity commands"));
  }
}

}  // namespace
}  // namespace joule::daemon
