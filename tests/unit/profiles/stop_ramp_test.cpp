// SPDX-License-Identifier: Apache-2.0
// jouled's stop ramp from seeded random states: it comes to rest, never turns back, keeps its
// acceleration within the deceleration limit (once there) and its jerk within the limit, and
// without a jerk limit it brakes at the full deceleration.
#include "joule/profiles/stop_ramp.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

namespace joule::profiles {
namespace {

TEST(StopRamp, from_any_state_it_rests_without_turning_back_and_within_the_jerk_limit) {
  const unsigned seed = 20261221;
  std::printf("stop_ramp: seed %u\n", seed);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int n = 0; n < 2000; ++n) {
    const double A = 1 + 4999 * u(rng), J = 10 + 99990 * u(rng), h = 0.0005 + 0.0095 * u(rng);
    const double V = 0.1 + 199.9 * u(rng);
    RampState s{0.0, (2 * u(rng) - 1) * V, (2 * u(rng) - 1) * A};
    SCOPED_TRACE(::testing::Message() << "seed " << seed << " case " << n << ": A " << A << " J " << J << " h " << h
                                      << " v0 " << s.velocity << " a0 " << s.acceleration);
    const double sign = s.velocity > 0 ? 1.0 : -1.0;
    // The longest stop: the worst acceleration first undone at J, then v/A, then A/J again.
    const double bound_s = 2 * A / J + (std::abs(s.velocity) + A * A / J) / A + 10 * h;
    int steps = 0;
    for (; !s.at_rest() && steps < static_cast<int>(bound_s / h) + 10; ++steps) {
      const RampState next = stop_ramp_step(s, A, J, h);
      ASSERT_LE(std::abs(next.acceleration - s.acceleration), J * h * (1 + 1e-9) + 1e-9);
      ASSERT_GE(next.velocity * sign, 0.0) << "never turns back";
      ASSERT_LE(std::abs(next.acceleration), std::max(A, std::abs(s.acceleration)) * (1 + 1e-12));
      s = next;
    }
    ASSERT_TRUE(s.at_rest()) << "not at rest after " << steps << " periods";
  }
}

TEST(StopRamp, without_a_jerk_limit_it_brakes_at_the_deceleration) {
  RampState s{0.0, 10.0, 0.0};
  const double inf = std::numeric_limits<double>::infinity();
  s = stop_ramp_step(s, 100.0, inf, 0.01);
  EXPECT_DOUBLE_EQ(s.acceleration, -100.0);
  int steps = 1;
  while (!s.at_rest() && steps < 1000) {
    s = stop_ramp_step(s, 100.0, inf, 0.01);
    ++steps;
  }
  EXPECT_TRUE(s.at_rest());
  EXPECT_NEAR(steps, 10, 1);                      // 10 rad/s at 100 rad/s² takes 0.1 s
  EXPECT_NEAR(s.position, 0.5 * 10 * 0.1, 0.06);  // v²/2A = 0.5 rad
  EXPECT_EQ(stop_ramp_step(RampState{}, 100.0, inf, 0.01).at_rest(), true) << "at rest stays at rest";
}

// The closed-form rest point against the ramp stepped finely from the same seeded states (where
// the ramp does not turn, the two are the same brake).
TEST(StopRamp, its_closed_form_rest_point_is_where_the_finely_stepped_ramp_rests) {
  const unsigned seed = 20261225;
  std::printf("stop_ramp distance: seed %u\n", seed);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int n = 0; n < 300; ++n) {
    const double A = 1 + 99 * u(rng), J = 10 + 4990 * u(rng), V = 0.1 + 19.9 * u(rng);
    RampState s{0.0, (2 * u(rng) - 1) * V, (2 * u(rng) - 1) * A};
    SCOPED_TRACE(::testing::Message() << "case " << n << ": A " << A << " J " << J << " v0 " << s.velocity << " a0 "
                                      << s.acceleration);
    const double want = stop_ramp_distance(s, A, J);
    ASSERT_TRUE(std::isfinite(want));
    const double h = 1e-5;
    RampState r = s;
    for (int k = 0; k < 10'000'000 && !r.at_rest(); ++k) r = stop_ramp_step(r, A, J, h);
    // The stepped ramp converges to it at O(h) (its last period, and its switching a period late).
    const double a0 = s.acceleration;
    EXPECT_NEAR(r.position, want, h * (2 * std::abs(s.velocity) + (a0 * a0 + A * A) / J) + 1e-9);
  }
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_DOUBLE_EQ(stop_ramp_distance({0.0, -10.0, 3.0}, 100.0, inf), -0.5);  // steps: v²/2D
}

}  // namespace
}  // namespace joule::profiles
