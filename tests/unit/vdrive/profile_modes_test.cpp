// SPDX-License-Identifier: Apache-2.0
// joule-vdrive's own profile generators, stepped period by period without a bus.
#include "joule/vdrive/profile_modes.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "joule/drives/cia402.hpp"

namespace joule::vdrive {
namespace {

namespace cw = drives::controlword;
constexpr std::uint16_t kEnabled = 0x000F;
constexpr double kT = 0.002;

TEST(ProfilePosition, a_rising_edge_of_bit_4_takes_the_target_and_a_trapezoid_within_the_limits_reaches_it) {
  ProfilePosition pp;
  pp.follow(1.0);
  const ProfilePosition::Parameters p{10.0, 100.0};
  // No edge, no set-point: the target written is not taken.
  EXPECT_DOUBLE_EQ(pp.step(kEnabled, 5.0, 0.0, p, kT), 1.0);
  EXPECT_FALSE(pp.setpoint_acknowledged());
  double prev = 1.0, prev_v = 0.0, peak_v = 0.0;
  int periods = 0;
  for (; periods < 5000 && !(periods > 0 && pp.at_target()); ++periods) {
    const std::uint16_t word = periods < 3 ? kEnabled | cw::kNewSetpoint : kEnabled;
    const double x = pp.step(word, 5.0, 0.0, p, kT);
    EXPECT_EQ(pp.setpoint_acknowledged(), periods < 3) << periods;  // while bit 4 stays high
    const double v = (x - prev) / kT;
    EXPECT_LE(std::abs(v), p.velocity_rad_s + 1e-9) << periods;
    if (!pp.at_target()) {
      EXPECT_LE(std::abs(v - prev_v), p.acceleration_rad_s2 * kT + 1e-9) << periods;
    }
    peak_v = std::max(peak_v, v);
    prev = x;
    prev_v = v;
  }
  EXPECT_TRUE(pp.at_target());
  EXPECT_DOUBLE_EQ(prev, 5.0);
  EXPECT_NEAR(peak_v, p.velocity_rad_s, 1e-9);  // 4 rad at 10 rad/s, 100 rad/s²: it cruises
  // About 4/10 + 10/100 s (a trapezoid with its ramps).
  EXPECT_NEAR(periods * kT, 0.5, 0.02);
}

TEST(ProfilePosition, an_absolute_target_counts_from_the_origin_and_a_relative_one_from_where_it_is) {
  const ProfilePosition::Parameters p{50.0, 1000.0};
  ProfilePosition pp;
  pp.follow(0.0);
  auto run = [&](std::uint16_t extra, double target, double origin) {
    double x = pp.step(kEnabled | cw::kNewSetpoint | extra, target, origin, p, kT);
    for (int i = 0; i < 5000 && !pp.at_target(); ++i) x = pp.step(kEnabled | extra, target, origin, p, kT);
    return x;
  };
  EXPECT_DOUBLE_EQ(run(0, 2.0, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(run(cw::kRelative, -1.0, 0.5), 1.5);
  // Leaving profile position: the generator sits where the motor is.
  pp.follow(7.0);
  EXPECT_TRUE(pp.at_target());
  EXPECT_DOUBLE_EQ(pp.step(kEnabled, 2.0, 0.0, p, kT), 7.0);
}

// The generator's trapezoid is exact in time: its duration θ/V + V/(2A) + V/(2D) to within a
// period, the deceleration its own (0x6084), and its position at each period the closed form's.
TEST(ProfilePosition, runs_the_exact_trapezoid_with_its_own_deceleration) {
  const ProfilePosition::Parameters p{6.0, 30.0, 60.0};
  ProfilePosition pp;
  pp.follow(0.0);
  const double theta = 3.0, V = 6.0, A = 30.0, D = 60.0;
  const double t_a = V / A, t_c = (theta - V * V / (2 * A) - V * V / (2 * D)) / V, t_d = V / D;
  double x = 0.0;
  int n = 0;
  for (; n < 10000; ++n) {
    x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), theta, 0.0, p, kT);
    const double t = (n + 1) * kT;
    double want = 0.0;
    if (t < t_a) {
      want = 0.5 * A * t * t;
    } else if (t < t_a + t_c) {
      want = 0.5 * A * t_a * t_a + V * (t - t_a);
    } else if (t < t_a + t_c + t_d) {
      const double u = t_a + t_c + t_d - t;
      want = theta - 0.5 * D * u * u;
    } else {
      want = theta;
    }
    ASSERT_NEAR(x, want, 1e-9) << n;
    if (pp.at_target()) break;
  }
  EXPECT_NEAR((n + 1) * kT, t_a + t_c + t_d, kT);
  EXPECT_DOUBLE_EQ(x, theta);
}

TEST(ProfilePosition, a_set_point_taken_at_once_from_motion_stops_and_comes_back_where_it_must) {
  const ProfilePosition::Parameters p{10.0, 50.0, 50.0};
  ProfilePosition pp;
  pp.follow(0.0);
  double x = 0.0;
  for (int n = 0; n < 150; ++n) x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), 5.0, 0.0, p, kT);
  ASSERT_GT(pp.velocity_rad_s(), 5.0);
  // A target behind it, taken immediately (bit 5): it brakes at D, passes its stop and comes back.
  const double stop_at = x + pp.velocity_rad_s() * pp.velocity_rad_s() / (2 * 50.0);
  double furthest = x;
  for (int n = 0; n < 5000 && !(n > 2 && pp.at_target()); ++n) {
    x = pp.step(kEnabled | cw::kChangeSetImmediately | (n < 2 ? cw::kNewSetpoint : 0), 0.5, 0.0, p, kT);
    furthest = std::max(furthest, x);
  }
  EXPECT_NEAR(furthest, stop_at, 0.02);
  EXPECT_DOUBLE_EQ(x, 0.5);
  // Without bit 5 a new set-point waits until the running one is reached.
  for (int n = 0; n < 20; ++n) x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), 4.0, 0.0, p, kT);
  for (int n = 0; n < 4; ++n) x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), -1.0, 0.0, p, kT);
  double top = x;
  for (int n = 0; n < 5000 && !(pp.at_target() && x == -1.0); ++n) {
    x = pp.step(kEnabled, -1.0, 0.0, p, kT);
    top = std::max(top, x);
  }
  EXPECT_DOUBLE_EQ(top, 4.0);  // it reached 4 first
  EXPECT_DOUBLE_EQ(x, -1.0);
}

TEST(ProfilePosition, halt_brakes_to_rest_and_its_release_goes_on_to_the_target) {
  const ProfilePosition::Parameters p{10.0, 50.0, 25.0};
  ProfilePosition pp;
  pp.follow(0.0);
  double x = 0.0;
  for (int n = 0; n < 100; ++n) x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), 8.0, 0.0, p, kT);
  const double v = pp.velocity_rad_s(), stop_at = x + v * v / (2 * 25.0);
  for (int n = 0; n < 1000; ++n) x = pp.step(kEnabled | cw::kHalt, 8.0, 0.0, p, kT);
  EXPECT_NEAR(x, stop_at, 1e-6);
  EXPECT_EQ(pp.velocity_rad_s(), 0.0);
  EXPECT_FALSE(pp.at_target());
  for (int n = 0; n < 5000 && !pp.at_target(); ++n) x = pp.step(kEnabled, 8.0, 0.0, p, kT);
  EXPECT_DOUBLE_EQ(x, 8.0);
}

// 0x6086 = 3: the jerk-limited ramp. From rest, 7 pieces exact in time: the duration
// θ/V + V/A + A/J (with a cruise and equal ramps), the acceleration never above A and never
// changing faster than J, and the end exactly at the target.
TEST(ProfilePosition, the_jerk_limited_ramp_runs_the_s_curve_exactly_in_time) {
  const double theta = 3.0, V = 6.0, A = 30.0, J = 600.0;
  const ProfilePosition::Parameters p{V, A, A, J};
  ProfilePosition pp;
  pp.follow(0.0);
  double x = 0.0, prev_a = 0.0, peak_a = 0.0, peak_v = 0.0;
  int n = 0;
  for (; n < 10000; ++n) {
    x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), theta, 0.0, p, kT);
    const double a = pp.acceleration_rad_s2();
    ASSERT_LE(std::abs(a - prev_a), J * kT + 1e-9) << n;
    peak_a = std::max(peak_a, std::abs(a));
    peak_v = std::max(peak_v, pp.velocity_rad_s());
    prev_a = a;
    if (pp.at_target()) break;
  }
  const double duration = theta / V + V / A + A / J;  // 0.5 + 0.2 + 0.05
  EXPECT_NEAR((n + 1) * kT, duration, kT);
  EXPECT_DOUBLE_EQ(x, theta);
  EXPECT_NEAR(peak_a, A, 1e-9);
  EXPECT_NEAR(peak_v, V, 1e-9);
  // Halfway through the cruise it is where the closed form says: V·(t − (V/A + A/J)/2).
  ProfilePosition again;
  again.follow(0.0);
  const int half = static_cast<int>(std::lround(duration / 2 / kT));
  for (int k = 0; k < half; ++k) x = again.step(kEnabled | (k < 2 ? cw::kNewSetpoint : 0), theta, 0.0, p, kT);
  EXPECT_NEAR(x, V * (half * kT - (V / A + A / J) / 2), 1e-9);
}

// Seeded random limits, targets, halts and set-points taken at once in the middle of moves:
// the jerk-limited generator never steps its acceleration by more than J·T, never passes the
// profile velocity or the larger of its accelerations, and every move ends at its target.
TEST(ProfilePosition, the_jerk_limited_ramp_holds_its_limits_through_halts_and_new_set_points) {
  const unsigned seed = 20261225;
  std::printf("seed %u\n", seed);
  std::mt19937 rng(seed);
  auto uni = [&rng](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  int ends = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const ProfilePosition::Parameters p{uni(0.5, 20.0), uni(1.0, 200.0), uni(1.0, 200.0), uni(5.0, 5000.0)};
    ProfilePosition pp;
    pp.follow(uni(-5.0, 5.0));
    double target = uni(-20.0, 20.0), prev_a = 0.0;
    bool halted = false;
    std::uint16_t extra = 0;
    int edge = 0;  // periods bit 4 stays high
    for (int n = 0; n < 40000; ++n) {
      const double r = uni(0.0, 1.0);
      if (r < 0.002) {  // a new target, taken at once
        target = uni(-20.0, 20.0);
        extra = cw::kChangeSetImmediately;
        edge = 2;
      } else if (r < 0.003) {
        halted = !halted;
      }
      if (n == 0) edge = 2;
      const std::uint16_t word = kEnabled | extra | (edge > 0 ? cw::kNewSetpoint : 0) | (halted ? cw::kHalt : 0);
      edge = edge > 0 ? edge - 1 : 0;
      const double x = pp.step(word, target, 0.0, p, kT);
      const double a = pp.acceleration_rad_s2();
      ASSERT_TRUE(std::isfinite(x)) << trial << " " << n;
      ASSERT_LE(std::abs(a - prev_a), p.jerk_rad_s3 * kT * (1 + 1e-9) + 1e-9) << trial << " " << n;
      ASSERT_LE(std::abs(a), std::max(p.acceleration_rad_s2, p.deceleration_rad_s2) * (1 + 1e-9)) << trial;
      ASSERT_LE(std::abs(pp.velocity_rad_s()), p.velocity_rad_s * (1 + 1e-9) + 1e-9) << trial << " " << n;
      prev_a = a;
      if (!halted && edge == 0 && pp.at_target() && n > 2) {
        ASSERT_DOUBLE_EQ(x, target) << trial;
        ++ends;
        break;
      }
    }
  }
  EXPECT_GT(ends, 150);  // most end within 40 000 periods (80 s)
}

TEST(ProfilePosition, halt_on_the_jerk_limited_ramp_brakes_to_rest_with_the_jerk_held) {
  const ProfilePosition::Parameters p{10.0, 50.0, 25.0, 400.0};
  ProfilePosition pp;
  pp.follow(0.0);
  double x = 0.0, prev_a = 0.0;
  for (int n = 0; n < 60; ++n) {  // still accelerating: its acceleration has to come off first
    x = pp.step(kEnabled | (n < 2 ? cw::kNewSetpoint : 0), 8.0, 0.0, p, kT);
    prev_a = pp.acceleration_rad_s2();
  }
  ASSERT_GT(prev_a, 0.0);
  const double at = x;
  for (int n = 0; n < 1000; ++n) {
    x = pp.step(kEnabled | cw::kHalt, 8.0, 0.0, p, kT);
    ASSERT_LE(std::abs(pp.acceleration_rad_s2() - prev_a), 400.0 * kT + 1e-9) << n;
    ASSERT_GE(pp.velocity_rad_s(), -1e-9) << n;  // to rest, never back
    prev_a = pp.acceleration_rad_s2();
  }
  EXPECT_EQ(pp.velocity_rad_s(), 0.0);
  EXPECT_GT(x, at);
  EXPECT_LT(x, 8.0);
  for (int n = 0; n < 5000 && !pp.at_target(); ++n) x = pp.step(kEnabled, 8.0, 0.0, p, kT);
  EXPECT_DOUBLE_EQ(x, 8.0);
}

TEST(ProfileVelocity, ramps_to_the_target_at_the_profile_acceleration_and_resets_to_rest) {
  ProfileVelocity pv;
  double v = 0.0;
  for (int i = 0; i < 10; ++i) v = pv.step(4.0, 100.0, kT);
  EXPECT_NEAR(v, 2.0, 1e-12);  // 10 periods of 0.2 rad/s
  for (int i = 0; i < 20; ++i) v = pv.step(4.0, 100.0, kT);
  EXPECT_DOUBLE_EQ(v, 4.0);
  v = pv.step(-4.0, 100.0, kT);
  EXPECT_NEAR(v, 3.8, 1e-12);
  pv.reset();
  EXPECT_NEAR(pv.step(0.0, 100.0, kT), 0.0, 1e-15);
}

}  // namespace
}  // namespace joule::vdrive
