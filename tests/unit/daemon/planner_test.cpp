// SPDX-License-Identifier: Apache-2.0
// jouled's move planner: every number a client sends is bounded and checked before anything
// moves (durations, deadlines, targets, limits), refusals say why, and no plan carries a value
// that is not finite. Seeded random requests over wide ranges, the seed printed.
#include "joule/daemon/planner.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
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

}  // namespace
}  // namespace joule::daemon
