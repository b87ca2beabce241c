// SPDX-License-Identifier: Apache-2.0
// Every value of ../shared/paper-notes.md: the paper's correct ones, its misprints corrected, and
// the optima beyond it.
#include <gtest/gtest.h>

#include "joule/profiles/optimal.hpp"
#include "joule/profiles/paper_table.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::profiles {
namespace {

double m_of(Kind k, Timing t) { return closed_form_m(k, t); }

TEST(PaperValues, the_parabola_is_12_and_the_optimal_kind_without_limits_is_the_parabola) {
  EXPECT_DOUBLE_EQ(m_of(Kind::kParabolic, {}), 12.0);
  const Plan p = plan_move(Kind::kOptimal, 1.0, 1.0);
  EXPECT_NEAR(p.profile.m(), 12.0, 1e-12);
  EXPECT_NEAR(p.profile.peak_velocity(), 1.5, 1e-12);
  for (double t = 0.0; t <= 1.0; t += 0.05) {
    EXPECT_NEAR(p.profile.at(t).velocity, 6.0 * t * (1.0 - t), 1e-12);
  }
}

TEST(PaperValues, trapezoid_is_best_at_one_third_with_m_13_5) {
  const Plan p = plan_move(Kind::kTrapezoid, 1.0, 1.0);
  EXPECT_NEAR(p.profile.timing().x1, 1.0 / 3.0, 1e-9);
  EXPECT_NEAR(p.profile.m(), 13.5, 1e-12);
}

TEST(PaperValues, quadratic_spline_is_best_at_one_sixth_with_m_18) {
  const Plan p = plan_move(Kind::kQuadraticSpline, 1.0, 1.0);
  EXPECT_NEAR(p.profile.timing().x1, 1.0 / 6.0, 1e-9);
  EXPECT_NEAR(p.profile.m(), 18.0, 1e-12);
}

TEST(PaperValues, table1_grid_values) {
  EXPECT_NEAR(m_of(Kind::kSCurve, {0.1, 0.2, 1}), 17.007, 5e-4);
  EXPECT_NEAR(m_of(Kind::kSCurve, {0.1, 0.3, 1}), 16.461, 5e-4);     // the step-0.10 grid's true minimum
  EXPECT_NEAR(m_of(Kind::kSCurve, {0.05, 0.30, 1}), 14.903, 6e-4);   // 14.90248, printed rounded up
  EXPECT_NEAR(m_of(Kind::kSCurve, {0.01, 0.32, 1}), 13.7779, 5e-5);  // published as 13.779
  EXPECT_NEAR(m_of(Kind::kSCurve, {0.01, 0.33, 1}), 13.7727, 5e-5);  // the step-0.01 grid's minimum
  EXPECT_LT(m_of(Kind::kSCurve, {0.1, 0.3, 1}), m_of(Kind::kSCurve, {0.1, 0.2, 1}));
}

TEST(PaperValues, s_curve_optimum_at_the_floor_is_x2_0_32773_m_13_77222_and_says_so) {
  const Plan p = plan_move(Kind::kSCurve, 1.0, 1.0);
  EXPECT_DOUBLE_EQ(p.profile.timing().x1, kJerkTimeFloor);
  EXPECT_NEAR(p.profile.timing().x2, 0.32773, 5e-6);
  EXPECT_NEAR(p.profile.m(), 13.77222, 5e-6);
  EXPECT_NE(p.note().find("floor 0.01"), std::string::npos) << p.note();
}

TEST(PaperValues, s_curve_infimum_is_the_trapezoid_as_x1_goes_to_zero) {
  double previous = 1e9;
  for (double x1 : {0.05, 0.01, 1e-3, 1e-4, 1e-6}) {
    double best = 1e9;
    for (double x2 = x1; x2 <= 0.5 - x1; x2 += 1e-4) best = std::min(best, m_of(Kind::kSCurve, {x1, x2, 1}));
    EXPECT_LT(best, previous);
    EXPECT_GT(best, 13.5);
    previous = best;
  }
  EXPECT_NEAR(previous, 13.5, 1e-3);
}

TEST(PaperValues, as_curve_optimum_at_the_floor_is_r2_0_98065_m_13_770876) {
  const Plan p = plan_move(Kind::kAsCurve, 1.0, 1.0);
  EXPECT_DOUBLE_EQ(p.profile.timing().x1, kJerkTimeFloor);
  EXPECT_NEAR(p.profile.timing().r2, 0.98065, 5e-6);
  // The notes give x2 = 0.33110; the minimum is at 0.330989 (M there 13.7708755 against
  // 13.7708767 at 0.33110): the surface is flat to 1e-6 along x2 and the digest's x2 is off in its
  // fourth digit. M agrees with the notes.
  EXPECT_NEAR(p.profile.timing().x2, 0.330989, 5e-6);
  EXPECT_NEAR(p.profile.m(), 13.770876, 5e-7);
  EXPECT_LT(p.profile.m(), m_of(Kind::kAsCurve, {0.01, 0.33110, 0.98065}));
}

TEST(PaperValues, as_curve_published_optimum_belongs_to_x2_0_33_not_0_35) {
  EXPECT_NEAR(m_of(Kind::kAsCurve, {0.01, 0.35, 0.98}), 13.8033, 5e-5);
  EXPECT_NEAR(m_of(Kind::kAsCurve, {0.01, 0.33, 0.98}), 13.77099, 5e-6);
}

TEST(PaperValues, table2_recomputed_flags_exactly_the_papers_errors) {
  int wrong_m = 0;
  for (const PaperTableRow& row : paper_table2()) {
    const double m = m_of(row.kind, row.timing);
    if (!matches_published(row.m, m)) {
      ++wrong_m;
      SCOPED_TRACE(std::string(row.row) + " " + std::string(to_string(row.kind)));
      // The three misprints of the notes: S-curve 13.779 (13.7779), AS-curve 13.771 (13.8033),
      // quadratic spline at T/9 108 (19.837: the factor (1−2x1)² was dropped).
      const bool known = (row.kind == Kind::kSCurve && row.m.value == 13.779) ||
                         (row.kind == Kind::kAsCurve && row.m.value == 13.771) ||
                         (row.kind == Kind::kQuadraticSpline && row.m.value == 108.0);
      EXPECT_TRUE(known) << "published " << row.m.value << ", correct " << m;
    }
  }
  EXPECT_EQ(wrong_m, 3);
  const double spline_b = m_of(Kind::kQuadraticSpline, {1.0 / 9.0, 0, 1});
  EXPECT_NEAR(spline_b, 19.837, 5e-4);
  EXPECT_NEAR((spline_b / 12 - 1) * 100, 65.3, 0.05);
  EXPECT_NEAR(4.0 / (3.0 * (1.0 / 81.0)), 108.0, 1e-9);  // the misprint: (1−2x1)² dropped
  // The paper's "ratio as high as 6:1" against the spline's optimum is 108/18; the true one 1.10.
  EXPECT_NEAR(108.0 / 18.0, 6.0, 1e-12);
  EXPECT_NEAR(spline_b / 18.0, 1.10, 5e-3);
}

TEST(PaperValues, table2_rows_a_and_b) {
  EXPECT_NEAR(m_of(Kind::kTrapezoid, {1.0 / 7, 0, 1}), 19.06, 5e-3);
  EXPECT_NEAR(m_of(Kind::kQuadraticSpline, {1.0 / 7, 0, 1}), 18.29, 5e-3);
  EXPECT_NEAR(m_of(Kind::kSCurve, {1.0 / 7, 2.0 / 7, 1}), 17.86, 5e-3);
  EXPECT_NEAR(m_of(Kind::kAsCurve, {0.1, 0.2, 1.5}), 17.78, 5e-3);
  EXPECT_NEAR(m_of(Kind::kTrapezoid, {1.0 / 9, 0, 1}), 22.78, 5e-3);
  EXPECT_NEAR(m_of(Kind::kSCurve, {1.0 / 9, 2.0 / 9, 1}), 16.875, 5e-4);
  EXPECT_NEAR(m_of(Kind::kAsCurve, {0.01, 0.02, 15}), 76.95, 5e-3);
}

TEST(PaperValues, jerk_limited_optimum_is_bang_singular_bang) {
  // τ/T = (1 − √(1 − 24/Jn))/2, M = Jn² (τ/T)² / 3.
  for (double jn : {32.0, 40.0, 100.0, 459.1, 1e4}) {
    const double tau = (1.0 - std::sqrt(1.0 - 24.0 / jn)) / 2.0;
    const Plan p = plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, jn});
    EXPECT_NEAR(p.profile.timing().x1, tau, 1e-12);
    EXPECT_NEAR(p.profile.m(), jn * jn * tau * tau / 3.0, 1e-9 * p.profile.m());
    EXPECT_LE(p.profile.peak_jerk(), jn * (1 + 1e-12));
  }
  // At Jn = 32 it is the quadratic spline with x1 = 1/4.
  const Plan at32 = plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, 32.0});
  EXPECT_NEAR(at32.profile.m(), 64.0 / 3.0, 1e-9);
  EXPECT_NEAR(at32.profile.m(), m_of(Kind::kQuadraticSpline, {0.25, 0, 1}), 1e-9);
  // The paper's best S-curve (0.01, 0.33) has Jn = 459.1; the optimum with that jerk: 12.324.
  const Profile best_s = make_profile(Kind::kSCurve, {0.01, 0.33, 1}, 1.0, 1.0);
  EXPECT_NEAR(best_s.peak_jerk(), 459.1, 0.05);
  const Plan same_jerk = plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, best_s.peak_jerk()});
  EXPECT_NEAR(same_jerk.profile.m(), 12.324, 5e-4);
  EXPECT_NEAR(1.0 - same_jerk.profile.m() / best_s.m(), 0.105, 5e-4);
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, 31.9}), InfeasibleMove);
}

TEST(PaperValues, acceleration_limited_optimum) {
  for (double an : {4.0001, 4.5, 5.0, 5.9}) {
    const double t1 = (1.0 - std::sqrt(3.0 - 12.0 / an)) / 2.0;
    const Plan p = plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, an, Limits::kNone});
    EXPECT_NEAR(p.profile.m(), an * an * (2.0 * t1 + (1.0 - 2.0 * t1) / 3.0), 1e-9);
    EXPECT_LE(p.profile.peak_acceleration(), an * (1 + 1e-12));
  }
  EXPECT_NEAR(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, 6.5, Limits::kNone}).profile.m(), 12.0, 1e-12);
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{Limits::kNone, 3.9, Limits::kNone}), InfeasibleMove);
}

TEST(PaperValues, velocity_limited_optimum) {
  for (double vn : {1.05, 1.2, 1.4, 1.49}) {
    const double ta = 1.5 * (1.0 - 1.0 / vn);
    const Plan p = plan_move(Kind::kOptimal, 1.0, 1.0, Limits{vn, Limits::kNone, Limits::kNone});
    EXPECT_NEAR(p.profile.m(), 8.0 * vn * vn / (3.0 * ta), 1e-9 * p.profile.m());
    EXPECT_NEAR(p.profile.peak_velocity(), vn, 1e-12);
    EXPECT_NEAR(p.profile.at(ta / 2).velocity, vn * (1.0 - 0.25), 1e-12);
  }
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{1.0, Limits::kNone, Limits::kNone}), InfeasibleMove);
}

TEST(PaperValues, friction_does_not_change_the_shape_and_the_optimal_duration_is_the_fourth_root) {
  // E(T) = M c θ²/T³ + P_f T: T* = (3 M c θ² / P_f)^(1/4); there the fixed part is three times the dynamic.
  Motor m;
  m.inertia_kg_m2 = 2e-4;
  m.resistance_ohm = 0.8;
  m.torque_constant_nm_a = 0.12;
  m.standby_power_w = 3.0;
  m.constant_torque_nm = 0.02;
  const double theta = 6.0;
  const double c =
      m.resistance_ohm * m.inertia_kg_m2 * m.inertia_kg_m2 / (m.torque_constant_nm_a * m.torque_constant_nm_a);
  const double pf = m.standby_power_w + m.resistance_ohm * 0.02 * 0.02 / (0.12 * 0.12);
  for (Kind k : {Kind::kOptimal, Kind::kTrapezoid, Kind::kQuadraticSpline}) {
    const DurationPlan d = optimize_duration(k, theta, {}, m);
    const double mk = d.plan.profile.m();
    const double t_star = std::pow(3.0 * mk * c * theta * theta / pf, 0.25);
    EXPECT_NEAR(d.plan.profile.duration(), t_star, 1e-6 * t_star) << to_string(k);
    const double dynamic = mk * c * theta * theta / std::pow(t_star, 3);
    EXPECT_NEAR(pf * t_star, 3.0 * dynamic, 1e-5 * pf * t_star);
    EXPECT_FALSE(d.deadline_bound);
  }
}

}  // namespace
}  // namespace joule::profiles
