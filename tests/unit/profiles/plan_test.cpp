// SPDX-License-Identifier: Apache-2.0
// Energy-optimal timing under limits: against a dense brute-force search, the optimal kind
// against every other kind, limits respected, infeasible moves explained.
#include "joule/profiles/plan.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "joule/profiles/optimal.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;
using ::testing::HasSubstr;

bool within(const Profile& p, const Limits& l, double slack = 1e-9) {
  return p.peak_velocity() <= l.velocity * (1 + slack) && p.peak_acceleration() <= l.acceleration * (1 + slack) &&
         p.peak_jerk() <= l.jerk * (1 + slack);
}

// Random limits scaled to the move so that each binds about half the time.
Limits random_limits(std::mt19937_64& rng, double theta, double T) {
  const double th = std::abs(theta);
  Limits l;
  if (uniform(rng, 0, 1) < 0.5) l.velocity = log_uniform(rng, 1.1, 2.0) * th / T;
  if (uniform(rng, 0, 1) < 0.5) l.acceleration = log_uniform(rng, 4.6, 12.0) * th / (T * T);
  if (uniform(rng, 0, 1) < 0.5) l.jerk = log_uniform(rng, 60.0, 3000.0) * th / (T * T * T);
  return l;
}

std::optional<Motor> random_motor(std::mt19937_64& rng) {
  if (uniform(rng, 0, 1) < 0.5) return std::nullopt;
  Motor m;
  m.inertia_kg_m2 = log_uniform(rng, 1e-5, 1e-2);
  m.resistance_ohm = log_uniform(rng, 0.1, 5.0);
  m.torque_constant_nm_a = log_uniform(rng, 0.02, 1.0);
  m.viscous_nm_s_rad = uniform(rng, 0, 1) < 0.5 ? 0.0 : log_uniform(rng, 1e-5, 1e-1);
  return m;
}

double cost(const Profile& p, const std::optional<Motor>& m) { return m ? energy(p, *m).copper_j : p.m(); }

// The best feasible cost over a dense grid of every parameter (x1 down to the floor, or free
// under a jerk limit): independent of the optimiser's search and of its x1 rule.
std::optional<double> brute_force(Kind kind, double theta, double T, const Limits& l, const std::optional<Motor>& m) {
  std::optional<double> best;
  auto consider = [&](const Timing& t) {
    if (!validate(kind, t).empty()) return;
    const Profile p = make_profile(kind, t, theta, T);
    if (!within(p, l)) return;
    const double c = cost(p, m);
    if (!best || c < *best) best = c;
  };
  const double x1_floor = l.has_jerk() ? 1e-4 : kJerkTimeFloor;
  switch (kind) {
    case Kind::kTrapezoid:
      for (int i = 1; i <= 5000; ++i) consider({0.5 * i / 5000, 0, 1});
      break;
    case Kind::kQuadraticSpline:
      for (int i = 1; i <= 5000; ++i) consider({0.25 * i / 5000, 0, 1});
      break;
    case Kind::kSCurve:
      for (int i = 1; i <= 300; ++i) {
        const double x2 = 0.5 * i / 300;
        for (int k = 0; k <= 100; ++k) {
          const double hi = std::min(x2, 0.5 - x2);
          if (hi < x1_floor) break;
          consider({x1_floor * std::pow(hi / x1_floor, k / 100.0), x2, 1});
        }
      }
      break;
    case Kind::kAsCurve:
      for (int r = 0; r <= 40; ++r) {
        const double r2 = std::pow(4.0, -1.0 + 2.0 * r / 40);
        for (int i = 1; i <= 100; ++i) {
          const double x2 = i / 100.0 / (1.0 + r2);
          for (int k = 0; k <= 24; ++k) {
            const double hi = std::min(x2, 1.0 / (1.0 + r2) - x2);
            if (hi < x1_floor) break;
            consider({x1_floor * std::pow(hi / x1_floor, k / 24.0), x2, r2});
          }
        }
      }
      break;
    default: break;
  }
  return best;
}

TEST(Plan, optimiser_is_never_beaten_by_a_dense_brute_force_search) {
  std::mt19937_64 rng(joule::testing::test_seed("brute_force"));
  int feasible_cases = 0, infeasible_cases = 0;
  for (Kind kind : {Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve}) {
    const int cases = kind == Kind::kAsCurve ? 25 : 60;
    for (int i = 0; i < cases; ++i) {
      const double theta = uniform(rng, -4, 4), T = log_uniform(rng, 0.2, 5.0);
      Limits l = random_limits(rng, theta, T);
      if (kind == Kind::kTrapezoid) l.jerk = Limits::kNone;
      const auto motor = random_motor(rng);
      const auto brute = brute_force(kind, theta, T, l, motor);
      SCOPED_TRACE(std::string(to_string(kind)) + " case " + std::to_string(i));
      try {
        const Plan p = plan_move(kind, theta, T, l, motor);
        ++feasible_cases;
        EXPECT_TRUE(within(p.profile, l));
        if (brute) {
          EXPECT_LE(cost(p.profile, motor), *brute * (1 + 1e-9));
        }
      } catch (const InfeasibleMove& e) {
        ++infeasible_cases;
        EXPECT_FALSE(brute) << "the grid found a feasible timing the optimiser missed: " << e.what();
      }
    }
  }
  std::printf("brute force: %d feasible, %d infeasible cases\n", feasible_cases, infeasible_cases);
  EXPECT_GT(feasible_cases, 100);
}

TEST(Plan, optimal_kind_is_never_above_any_other_kind_under_the_same_limits) {
  std::mt19937_64 rng(joule::testing::test_seed("optimal_vs_kinds"));
  int compared = 0;
  for (int i = 0; i < 400; ++i) {
    const double theta = uniform(rng, -10, 10), T = log_uniform(rng, 0.1, 10.0);
    const Limits l = random_limits(rng, theta, T);
    double opt = 0;
    try {
      const Plan p = plan_move(Kind::kOptimal, theta, T, l);
      EXPECT_TRUE(within(p.profile, l));
      opt = p.profile.integral_acceleration_squared();
    } catch (const InfeasibleMove&) {
      for (Kind k : {Kind::kParabolic, Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve}) {
        EXPECT_THROW(plan_move(k, theta, T, l), InfeasibleMove) << to_string(k);
      }
      continue;
    }
    for (Kind k : {Kind::kParabolic, Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve}) {
      try {
        const Plan p = plan_move(k, theta, T, l);
        EXPECT_LE(opt, p.profile.integral_acceleration_squared() * (1 + 1e-9)) << to_string(k) << " case " << i;
        ++compared;
      } catch (const InfeasibleMove&) {}
    }
  }
  std::printf("optimal compared against %d feasible plans of other kinds\n", compared);
  EXPECT_GT(compared, 500);
}

TEST(Plan, the_general_search_agrees_with_every_closed_form) {
  const double inf = Limits::kNone;
  struct Case {
    double v, a, j;
  };
  for (const Case c : {Case{1.2, inf, inf}, Case{1.45, inf, inf}, Case{inf, 4.5, inf}, Case{inf, 5.8, inf},
                       Case{inf, inf, 40.0}, Case{inf, inf, 459.1}, Case{inf, inf, 5000.0}}) {
    const OptimalShape closed = solve_optimal_shape(c.v, c.a, c.j, true);
    const OptimalShape general = solve_optimal_shape(c.v, c.a, c.j, false);
    ASSERT_TRUE(closed.feasible);
    ASSERT_TRUE(general.feasible);
    const Profile pc =
        Profile::from_shape(Kind::kOptimal, closed.timing, std::span(closed.pieces.data(), closed.count), 1, 1);
    const Profile pg =
        Profile::from_shape(Kind::kOptimal, general.timing, std::span(general.pieces.data(), general.count), 1, 1);
    EXPECT_NEAR(pg.m(), pc.m(), 1e-9 * pc.m()) << c.v << " " << c.a << " " << c.j;
    EXPECT_NEAR(pg.at(1.0 - 1e-15).position, 1.0, 1e-9);
  }
}

TEST(Plan, optimal_kind_under_combined_limits_ends_at_rest_at_theta_within_every_limit) {
  std::mt19937_64 rng(joule::testing::test_seed("optimal_combined"));
  int ok = 0;
  for (int i = 0; i < 2000; ++i) {
    const double theta = uniform(rng, -10, 10), T = log_uniform(rng, 0.1, 10.0);
    const Limits l = random_limits(rng, theta, T);
    try {
      const Plan p = plan_move(Kind::kOptimal, theta, T, l);
      const Segment& last = p.profile.segments().back();
      const double d = last.duration_s;
      EXPECT_NEAR(last.position + d * (last.velocity + d * (last.acceleration / 2 + d * last.jerk / 6)), theta,
                  1e-9 * std::abs(theta));
      EXPECT_NEAR(last.velocity + d * (last.acceleration + d * last.jerk / 2), 0.0, 1e-9 * p.profile.peak_velocity());
      EXPECT_TRUE(within(p.profile, l, 1e-9)) << i;
      if (l.has_jerk()) {
        EXPECT_TRUE(std::isfinite(p.profile.peak_jerk()));
      }
      ++ok;
    } catch (const InfeasibleMove& e) {
      EXPECT_GT(e.minimum_duration_s(), T * (1 - 1e-9));
    }
  }
  EXPECT_GT(ok, 1000);
}

TEST(Plan, time_optimal_duration_is_the_frontier_of_the_s_curve_family) {
  std::mt19937_64 rng(joule::testing::test_seed("time_optimal"));
  for (int i = 0; i < 40; ++i) {
    const double theta = uniform(rng, 0.1, 10);
    Limits l{log_uniform(rng, 0.5, 5), log_uniform(rng, 1, 50), log_uniform(rng, 5, 500)};
    const double t_opt = time_optimal_duration(theta, l);
    const MinimumDuration s = minimum_duration(Kind::kSCurve, theta, l);
    EXPECT_NEAR(s.duration_s, t_opt, 1e-6 * t_opt) << i;
    EXPECT_NO_THROW(plan_move(Kind::kOptimal, theta, t_opt * (1 + 1e-6), l));
    EXPECT_THROW(plan_move(Kind::kOptimal, theta, t_opt * (1 - 1e-4), l), InfeasibleMove);
  }
}

TEST(Plan, an_infeasible_move_names_the_binding_limit_and_the_shortest_duration) {
  const Limits l{2.0, Limits::kNone, Limits::kNone};
  try {
    plan_move(Kind::kTrapezoid, 10.0, 1.0, l);
    FAIL();
  } catch (const InfeasibleMove& e) {
    EXPECT_EQ(e.binding_limit(), "velocity");
    EXPECT_NEAR(e.minimum_duration_s(), 5.0, 1e-6);  // infimum θ/V as x1 -> 0
    EXPECT_THAT(e.what(), HasSubstr("exceeds the velocity limit"));
    EXPECT_THAT(e.what(), HasSubstr("shortest feasible duration is 5"));
  }
  try {
    plan_move(Kind::kTrapezoid, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, 100.0});
    FAIL();
  } catch (const InfeasibleMove& e) {
    EXPECT_EQ(e.binding_limit(), "jerk");
    EXPECT_TRUE(std::isinf(e.minimum_duration_s()));
    EXPECT_THAT(e.what(), HasSubstr("jerk is unbounded"));
  }
  const Limits va{2.0, 4.0, Limits::kNone};
  const MinimumDuration m = minimum_duration(Kind::kQuadraticSpline, 3.0, va);
  EXPECT_NO_THROW(plan_move(Kind::kQuadraticSpline, 3.0, m.duration_s * (1 + 1e-6), va));
  EXPECT_THROW(plan_move(Kind::kQuadraticSpline, 3.0, m.duration_s * (1 - 1e-4), va), InfeasibleMove);
  EXPECT_FALSE(m.binding_limit.empty());
}

TEST(Plan, a_binding_limit_moves_the_optimum_onto_it) {
  // Unconstrained the trapezoid peaks at 1.5 θ/T; with V = 1.3 θ/T it must cruise at exactly V.
  const Plan p = plan_move(Kind::kTrapezoid, 2.0, 1.0, Limits{2.6, Limits::kNone, Limits::kNone});
  EXPECT_NEAR(p.profile.peak_velocity(), 2.6, 1e-9);
  EXPECT_NEAR(p.profile.timing().x1, 1.0 - 1.0 / 1.3, 1e-9);
  EXPECT_THAT(p.note(), HasSubstr("velocity limit binds"));
  const double free_a =
      plan_move(Kind::kSCurve, 1.0, 1.0, Limits{Limits::kNone, Limits::kNone, 300.0}).profile.peak_acceleration();
  const Plan s = plan_move(Kind::kSCurve, 1.0, 1.0, Limits{Limits::kNone, 0.98 * free_a, 300.0});
  EXPECT_NEAR(s.profile.peak_acceleration(), 0.98 * free_a, 1e-8);
  EXPECT_NEAR(s.profile.peak_jerk(), 300.0, 1e-6);
  EXPECT_THAT(s.note(), HasSubstr("acceleration and jerk limits bind"));
}

TEST(Plan, paper_timing_gives_the_published_parameters) {
  for (Kind k : {Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve}) {
    const Plan p = plan_move(k, 1.0, 1.0, {}, std::nullopt, TimingMode::kPaper);
    EXPECT_EQ(p.profile.timing(), paper_timing(k));
  }
  EXPECT_NEAR(plan_move(Kind::kAsCurve, 1.0, 1.0, {}, std::nullopt, TimingMode::kPaper).profile.m(), 13.8033, 5e-5);
  EXPECT_THROW(
      plan_move(Kind::kSCurve, 1.0, 1.0, Limits{1.4, Limits::kNone, Limits::kNone}, std::nullopt, TimingMode::kPaper),
      InfeasibleMove);
}

TEST(Plan, explicit_timing_is_checked_against_the_limits) {
  EXPECT_NO_THROW(plan_move(Kind::kSCurve, Timing{0.1, 0.2, 1}, 1.0, 1.0, Limits{2.0, Limits::kNone, Limits::kNone}));
  try {
    plan_move(Kind::kSCurve, Timing{0.1, 0.2, 1}, 1.0, 1.0, Limits{1.0, Limits::kNone, Limits::kNone});
    FAIL();
  } catch (const InfeasibleMove& e) {
    EXPECT_EQ(e.binding_limit(), "velocity");
    EXPECT_NEAR(e.minimum_duration_s(), 1.0 / 0.7, 1e-12);
  }
}

TEST(Plan, zero_and_negative_moves) {
  const Plan z = plan_move(Kind::kSCurve, 0.0, 2.0, Limits{1.0, 1.0, 1.0});
  EXPECT_EQ(z.profile.peak_velocity(), 0.0);
  EXPECT_EQ(z.profile.at(1.0).position, 0.0);
  const Plan up = plan_move(Kind::kOptimal, 3.0, 2.0, Limits{2.0, 5.0, 50.0});
  const Plan down = plan_move(Kind::kOptimal, -3.0, 2.0, Limits{2.0, 5.0, 50.0});
  EXPECT_DOUBLE_EQ(down.profile.at(0.7).velocity, -up.profile.at(0.7).velocity);
  EXPECT_EQ(down.profile.at(2.0).position, -3.0);
}

TEST(Plan, bad_limits_and_motors_are_refused) {
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{-1.0, Limits::kNone, Limits::kNone}), std::invalid_argument);
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, Limits{std::nan(""), Limits::kNone, Limits::kNone}),
               std::invalid_argument);
  Motor m;
  EXPECT_THAT(m.validate(), HasSubstr("torque_constant"));
  EXPECT_THROW(plan_move(Kind::kOptimal, 1.0, 1.0, {}, m), std::invalid_argument);
}

TEST(Plan, the_energy_optimal_duration_respects_a_deadline_and_needs_fixed_losses) {
  Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  EXPECT_THAT(
      [&] {
        try {
          optimize_duration(Kind::kOptimal, 1.0, {}, m);
        } catch (const std::invalid_argument& e) {
          return std::string(e.what());
        }
        return std::string();
      }(),
      HasSubstr("no fixed losses"));
  const DurationPlan at_deadline = optimize_duration(Kind::kOptimal, 1.0, {}, m, 2.0);
  EXPECT_DOUBLE_EQ(at_deadline.plan.profile.duration(), 2.0);
  EXPECT_TRUE(at_deadline.deadline_bound);
  m.standby_power_w = 5.0;
  const DurationPlan free = optimize_duration(Kind::kOptimal, 1.0, {}, m);
  const DurationPlan capped = optimize_duration(Kind::kOptimal, 1.0, {}, m, free.plan.profile.duration() / 2);
  EXPECT_TRUE(capped.deadline_bound);
  EXPECT_GT(capped.energy.total_j(), free.energy.total_j());
  // With viscous friction there is no closed form; the minimum is still a minimum.
  m.viscous_nm_s_rad = 1e-3;
  const DurationPlan visc = optimize_duration(Kind::kSCurve, 1.0, Limits{Limits::kNone, Limits::kNone, 1e6}, m);
  const double T = visc.plan.profile.duration();
  for (double f : {0.9, 1.1}) {
    const Plan p = plan_move(Kind::kSCurve, 1.0, T * f, Limits{Limits::kNone, Limits::kNone, 1e6}, m);
    EXPECT_GT(energy(p.profile, m).total_j(), visc.energy.total_j());
  }
  EXPECT_THROW(optimize_duration(Kind::kOptimal, 10.0, Limits{1.0, Limits::kNone, Limits::kNone}, m, 5.0),
               InfeasibleMove);
}

TEST(Plan, axes_share_one_duration_and_the_slowest_sets_the_minimum) {
  Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.standby_power_w = 2.0;
  const std::vector<AxisMove> axes{{Kind::kOptimal, 1.0, Limits{1.0, Limits::kNone, Limits::kNone}, m},
                                   {Kind::kSCurve, -0.5, Limits{Limits::kNone, Limits::kNone, 100.0}, m}};
  const MultiAxisPlan p = optimize_axes_duration(axes);
  ASSERT_EQ(p.plans.size(), 2U);
  EXPECT_DOUBLE_EQ(p.plans[0].profile.duration(), p.plans[1].profile.duration());
  EXPECT_EQ(p.plans[1].profile.at(p.duration_s).position, -0.5);
  try {
    plan_axes(axes, 0.5);
    FAIL();
  } catch (const InfeasibleMove& e) {
    EXPECT_GE(e.minimum_duration_s(), 1.0);  // axis 0 needs more than θ/V = 1 s
    EXPECT_THAT(e.what(), HasSubstr("axis 0: optimal"));
  }
}

}  // namespace
}  // namespace joule::profiles
