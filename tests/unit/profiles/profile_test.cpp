// SPDX-License-Identifier: Apache-2.0
// Profiles as value types: closed forms against an independent quadrature of the sampled
// profile, boundary conditions, signs, and the validation of bad timing.
#include "joule/profiles/profile.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "quadrature.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::uniform;
using ::testing::HasSubstr;

// A random valid timing for a paper kind.
Timing random_timing(Kind kind, std::mt19937_64& rng) {
  switch (kind) {
    case Kind::kTrapezoid: return {uniform(rng, 0.01, 0.5), 0.0, 1.0};
    case Kind::kQuadraticSpline: return {uniform(rng, 0.01, 0.25), 0.0, 1.0};
    case Kind::kSCurve: {
      const double x2 = uniform(rng, 0.02, 0.49);
      return {uniform(rng, 0.005, std::min(x2, 0.5 - x2)), x2, 1.0};
    }
    case Kind::kAsCurve: {
      const double r2 = std::exp(uniform(rng, std::log(0.2), std::log(5.0)));
      const double x2 = uniform(rng, 0.02, 0.98 / (1.0 + r2) - 0.005);
      const double x1 = uniform(rng, 0.005, std::min(x2, 1.0 / (1.0 + r2) - x2));
      return {x1, x2, r2};
    }
    default: return {};
  }
}

constexpr std::array kPaperKinds{Kind::kParabolic, Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve,
                                 Kind::kAsCurve};

TEST(Profile, closed_forms_match_an_independent_quadrature_for_1000_random_timings_per_kind) {
  std::mt19937_64 rng(joule::testing::test_seed("closed_forms"));
  for (Kind kind : kPaperKinds) {
    const int cases = kind == Kind::kParabolic ? 50 : 1000;
    for (int i = 0; i < cases; ++i) {
      const Timing t = random_timing(kind, rng);
      const double theta = uniform(rng, -5.0, 5.0), T = std::exp(uniform(rng, std::log(0.05), std::log(20.0)));
      const Profile p = make_profile(kind, t, theta, T);
      const double acc = joule::testing::integrate([&](double s) { return std::pow(p.at(s).acceleration, 2); }, 0.0, T,
                                                   1e-13 * p.integral_acceleration_squared());
      const double vel = joule::testing::integrate([&](double s) { return std::pow(p.at(s).velocity, 2); }, 0.0, T,
                                                   1e-13 * p.integral_velocity_squared());
      const double m_numeric = acc * T * T * T / (theta * theta);
      SCOPED_TRACE(std::string(to_string(kind)) + " x1=" + std::to_string(t.x1) + " x2=" + std::to_string(t.x2) +
                   " r2=" + std::to_string(t.r2));
      EXPECT_NEAR(closed_form_m(kind, t), m_numeric, 1e-8 * m_numeric);
      EXPECT_NEAR(p.m(), closed_form_m(kind, t), 1e-11 * p.m());
      EXPECT_NEAR(p.integral_acceleration_squared(), acc, 1e-8 * acc);
      EXPECT_NEAR(p.integral_velocity_squared(), vel, 1e-8 * vel);
      if (::testing::Test::HasFailure()) return;
    }
  }
}

TEST(Profile, every_kind_ends_at_theta_and_at_rest) {
  std::mt19937_64 rng(joule::testing::test_seed("boundaries"));
  for (Kind kind : kPaperKinds) {
    for (int i = 0; i < 1000; ++i) {
      const Timing t = random_timing(kind, rng);
      const double theta = uniform(rng, -100.0, 100.0), T = uniform(rng, 0.01, 30.0);
      const Profile p = make_profile(kind, t, theta, T);
      const auto& last = p.segments().back();
      const double end_p =
          last.position + last.duration_s * (last.velocity + last.duration_s * (last.acceleration / 2 +
                                                                                last.duration_s * last.jerk / 6));
      const double end_v = last.velocity + last.duration_s * (last.acceleration + last.duration_s * last.jerk / 2);
      EXPECT_NEAR(end_p, theta, 1e-12 * std::abs(theta));
      EXPECT_NEAR(end_v, 0.0, 1e-12 * p.peak_velocity());
      EXPECT_EQ(p.at(0.0).velocity, 0.0);
      EXPECT_EQ(p.at(T).position, theta);
      EXPECT_EQ(p.at(T).velocity, 0.0);
      EXPECT_EQ(p.at(-1.0).position, 0.0);
      EXPECT_EQ(p.at(T + 1.0).position, theta);
      EXPECT_NEAR(p.segments().back().start_s + p.segments().back().duration_s, T, 1e-12 * T);
    }
  }
}

TEST(Profile, peaks_are_the_notes_closed_forms) {
  // θ = T = 1: S-curve v = 1/(1−x1−x2), a = v/x2, j = a/x1.
  const Profile s = make_profile(Kind::kSCurve, {0.1, 0.3, 1.0}, 1.0, 1.0);
  EXPECT_NEAR(s.peak_velocity(), 1.0 / 0.6, 1e-12);
  EXPECT_NEAR(s.peak_acceleration(), 1.0 / 0.6 / 0.3, 1e-12);
  EXPECT_NEAR(s.peak_jerk(), 1.0 / 0.6 / 0.3 / 0.1, 1e-9);
  const Profile as = make_profile(Kind::kAsCurve, {0.1, 0.2, 0.5}, 1.0, 1.0);
  const double v = 2.0 / (2.0 - 0.3 * 1.5);
  EXPECT_NEAR(as.peak_velocity(), v, 1e-12);
  EXPECT_NEAR(as.peak_acceleration(), v / 0.2 / 0.5, 1e-12);  // the shorter deceleration is steeper
  EXPECT_NEAR(as.peak_jerk(), v / 0.2 / 0.1 / 0.25, 1e-9);
  const Profile tr = make_profile(Kind::kTrapezoid, {0.25, 0.0, 1.0}, 2.0, 2.0);
  EXPECT_NEAR(tr.peak_velocity(), 1.0 / 0.75, 1e-12);
  EXPECT_TRUE(std::isinf(tr.peak_jerk()));
  const Profile pa = make_profile(Kind::kParabolic, {}, 1.0, 1.0);
  EXPECT_NEAR(pa.peak_velocity(), 1.5, 1e-12);
  EXPECT_NEAR(pa.peak_acceleration(), 6.0, 1e-12);
  EXPECT_TRUE(std::isinf(pa.peak_jerk()));
}

TEST(Profile, negative_moves_mirror_positive_ones_and_zero_moves_stay_put) {
  const Profile up = make_profile(Kind::kSCurve, {0.05, 0.3, 1.0}, 2.0, 1.5);
  const Profile down = make_profile(Kind::kSCurve, {0.05, 0.3, 1.0}, -2.0, 1.5);
  for (double t = 0.0; t <= 1.5; t += 0.01) {
    EXPECT_DOUBLE_EQ(down.at(t).position, -up.at(t).position);
    EXPECT_DOUBLE_EQ(down.at(t).velocity, -up.at(t).velocity);
  }
  EXPECT_DOUBLE_EQ(down.m(), up.m());
  EXPECT_DOUBLE_EQ(down.integral_acceleration_squared(), up.integral_acceleration_squared());
  const Profile zero = make_profile(Kind::kSCurve, {0.05, 0.3, 1.0}, 0.0, 1.5);
  EXPECT_EQ(zero.at(0.7).position, 0.0);
  EXPECT_EQ(zero.peak_velocity(), 0.0);
  EXPECT_EQ(zero.peak_jerk(), 0.0);
  EXPECT_DOUBLE_EQ(zero.m(), up.m());  // M describes the shape, whatever θ
}

TEST(Profile, special_cases_reduce_to_each_other) {
  const Timing spline{0.12, 0.12, 1.0};
  EXPECT_NEAR(closed_form_m(Kind::kSCurve, spline), closed_form_m(Kind::kQuadraticSpline, spline), 1e-12);
  const Timing s{0.05, 0.3, 1.0};
  EXPECT_NEAR(closed_form_m(Kind::kAsCurve, s), closed_form_m(Kind::kSCurve, s), 1e-12);
}

TEST(Profile, bad_timing_is_refused_naming_the_parameter_and_its_range) {
  auto message = [](Kind k, Timing t, double theta = 1.0, double T = 1.0) {
    try {
      make_profile(k, t, theta, T);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_THAT(message(Kind::kTrapezoid, {0.6, 0, 1}), HasSubstr("x1 = 0.6 is outside 0 < x1 <= 1/2"));
  EXPECT_THAT(message(Kind::kTrapezoid, {0.0, 0, 1}), HasSubstr("outside 0 < x1 <= 1/2"));
  EXPECT_THAT(message(Kind::kQuadraticSpline, {0.3, 0, 1}), HasSubstr("0 < x1 <= 1/4"));
  EXPECT_THAT(message(Kind::kSCurve, {0.3, 0.2, 1}), HasSubstr("0 < x1 <= x2"));
  EXPECT_THAT(message(Kind::kSCurve, {0.2, 0.4, 1}), HasSubstr("x1 + x2 <= 1/2"));
  EXPECT_THAT(message(Kind::kAsCurve, {0.1, 0.3, 2.0}), HasSubstr("(x1 + x2)(1 + r2) <= 1"));
  EXPECT_THAT(message(Kind::kAsCurve, {0.1, 0.3, -1.0}), HasSubstr("r2 = -1 must be > 0"));
  EXPECT_THAT(message(Kind::kSCurve, {std::nan(""), 0.3, 1}), HasSubstr("finite"));
  EXPECT_THAT(message(Kind::kParabolic, {}, 1.0, 0.0), HasSubstr("duration = 0 s is outside 0 < duration"));
  EXPECT_THAT(message(Kind::kParabolic, {}, 1.0, -2.0), HasSubstr("outside 0 < duration"));
  EXPECT_THAT(message(Kind::kParabolic, {}, std::nan(""), 1.0), HasSubstr("theta must be a finite"));
  EXPECT_THAT(message(Kind::kOptimal, {}), HasSubstr("plan_move"));
  EXPECT_FALSE(parse_kind("s_curve"));
  EXPECT_EQ(parse_kind("as-curve"), Kind::kAsCurve);
}

TEST(Profile, evaluation_at_segment_boundaries_is_continuous_in_position_and_velocity) {
  const Profile p = make_profile(Kind::kAsCurve, {0.05, 0.2, 1.7}, 3.0, 2.0);
  for (const Segment& s : p.segments()) {
    const double t = s.start_s;
    const State before = p.at(t - 1e-12), at = p.at(t);
    EXPECT_NEAR(before.position, at.position, 1e-9);
    EXPECT_NEAR(before.velocity, at.velocity, 1e-9);
    EXPECT_NEAR(before.acceleration, at.acceleration, 1e-6);  // S-curves have continuous acceleration
  }
}

}  // namespace
}  // namespace joule::profiles
