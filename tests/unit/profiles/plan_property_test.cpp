// SPDX-License-Identifier: Apache-2.0
// Seeded random moves over wide ranges, every kind: each move at or above its kind's shortest
// duration is planned within every limit, ends at θ at rest, and costs at least the single-limit
// optima of ../shared/paper-notes.md; each one below is refused with that shortest duration.
// JOULE_PROPERTY_CASES sets the moves per kind (default 10 000; the refusals are a tenth).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "allocation_counter.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;

int cases_per_kind() {
  if (const char* env = std::getenv("JOULE_PROPERTY_CASES")) return std::max(1, std::atoi(env));
  return 10000;
}

bool steps_acceleration(Kind k) { return k == Kind::kParabolic || k == Kind::kTrapezoid; }

// The issue's ranges: θ in [0.1, 20] rad, V in [0.5, 10], A in [1, 50], J in [5, 500].
struct Move {
  double theta = 0.0;
  Limits limits;
};

Move random_move(std::mt19937_64& rng, Kind kind) {
  Move m;
  m.theta = log_uniform(rng, 0.1, 20.0) * (uniform(rng, 0, 1) < 0.5 ? -1.0 : 1.0);
  m.limits = {log_uniform(rng, 0.5, 10.0), log_uniform(rng, 1.0, 50.0), log_uniform(rng, 5.0, 500.0)};
  if (steps_acceleration(kind)) m.limits.jerk = Limits::kNone;
  return m;
}

// The single-limit optima of the notes in normalised limits; 12 where the limit does not bind.
double m_velocity(double vn) {
  if (!(vn < 1.5)) return 12.0;
  const double ta = 1.5 * (1.0 - 1.0 / vn);
  return 8.0 * vn * vn / (3.0 * ta);
}
double m_acceleration(double an) {
  if (!(an < 6.0)) return 12.0;
  const double t1 = (1.0 - std::sqrt(3.0 - 12.0 / an)) / 2.0;  // 4 <= an < 6: no cancellation
  return an * an * (2.0 * t1 + (1.0 - 2.0 * t1) / 3.0);
}
double m_jerk(double jn) {
  if (std::isinf(jn)) return 12.0;
  const double tau = 12.0 / jn / (1.0 + std::sqrt(1.0 - 24.0 / jn));  // (1 − √(1 − 24/jn))/2
  return jn * jn * tau * tau / 3.0;
}

// Every invariant of a plan; returns the number of failed checks (reported by the caller).
::testing::AssertionResult holds(const Plan& p, double theta, double T, const Limits& l) {
  const Profile& q = p.profile;
  const double slack = 1e-9;
  if (!(q.peak_velocity() <= l.velocity * (1 + slack)) || !(q.peak_acceleration() <= l.acceleration * (1 + slack)) ||
      !(q.peak_jerk() <= l.jerk * (1 + slack))) {
    return ::testing::AssertionFailure() << "a limit is exceeded: v " << q.peak_velocity() << "/" << l.velocity
                                         << ", a " << q.peak_acceleration() << "/" << l.acceleration << ", j "
                                         << q.peak_jerk() << "/" << l.jerk;
  }
  const Segment& last = q.segments().back();
  const State end = segment_state(last, last.duration_s);
  const double end_p = end.position, end_v = end.velocity, end_a = end.acceleration;
  if (!(std::abs(end_p - theta) <= 1e-9 * std::abs(theta))) return ::testing::AssertionFailure() << "ends at " << end_p;
  if (!(std::abs(end_v) <= 1e-9 * q.peak_velocity())) return ::testing::AssertionFailure() << "end velocity " << end_v;
  if (std::isfinite(q.peak_jerk()) && !(std::abs(end_a) <= 1e-9 * q.peak_acceleration())) {
    return ::testing::AssertionFailure() << "end acceleration " << end_a;
  }
  if (!(std::abs(q.duration() - T) <= 1e-12 * T)) return ::testing::AssertionFailure() << "duration " << q.duration();
  const double th = std::abs(theta);
  const double bound = std::max(
      {m_velocity(l.velocity * T / th), m_acceleration(l.acceleration * T * T / th), m_jerk(l.jerk * T * T * T / th)});
  if (!(q.m() >= bound * (1 - 1e-9)))
    return ::testing::AssertionFailure() << "M " << q.m() << " below the bound " << bound;
  return ::testing::AssertionSuccess();
}

class EveryKind : public ::testing::TestWithParam<Kind> {};

TEST_P(EveryKind, plans_every_move_at_or_above_its_shortest_duration_and_refuses_every_one_below) {
  const Kind kind = GetParam();
  std::mt19937_64 rng(
      joule::testing::test_seed((std::string("plan_property_") + std::string(to_string(kind))).c_str()));
  const int n = cases_per_kind();
  int planned = 0, refused = 0, failures = 0;
  for (int i = 0; i < n && failures < 10; ++i) {
    const Move m = random_move(rng, kind);
    const double t_min = minimum_duration(kind, m.theta, m.limits).duration_s;
    // Every tenth move right at the frontier.
    const double over = i % 10 == 0 ? 1e-12 : uniform(rng, 0, 1) * (1.0 - 1e-12) + 1e-12;
    const double T = t_min * (1.0 + over);
    auto describe = [&] {
      char buf[256];
      std::snprintf(buf, sizeof buf, "case %d: --theta %.17g --duration %.17g --vmax %.17g --amax %.17g --jmax %.17g",
                    i, m.theta, T, m.limits.velocity, m.limits.acceleration, m.limits.jerk);
      return std::string(buf);
    };
    if (!(std::isfinite(t_min) && t_min > 0.0) || t_min < time_optimal_duration(m.theta, m.limits) * (1 - 1e-12)) {
      ADD_FAILURE() << describe() << ": shortest duration " << t_min << " against the time optimum "
                    << time_optimal_duration(m.theta, m.limits);
      ++failures;
      continue;
    }
    try {
      const Plan p = plan_move(kind, m.theta, T, m.limits);
      const auto ok = holds(p, m.theta, T, m.limits);
      if (!ok) {
        ADD_FAILURE() << describe() << ": " << ok.message();
        ++failures;
      }
      ++planned;
    } catch (const std::exception& e) {
      ADD_FAILURE() << describe() << ": refused a feasible move: " << e.what();
      ++failures;
    }
    if (i % 10 != 5) continue;
    // A move below the shortest duration, by 1e-9 to a half.
    const double below = t_min * (1.0 - log_uniform(rng, 1e-9, 0.5));
    try {
      plan_move(kind, m.theta, below, m.limits);
      ADD_FAILURE() << describe() << ": planned " << below << " s below the shortest duration " << t_min;
      ++failures;
    } catch (const InfeasibleMove& e) {
      ++refused;
      if (!(std::abs(e.minimum_duration_s() - t_min) <= 1e-12 * t_min)) {
        ADD_FAILURE() << describe() << ": refusal says " << e.minimum_duration_s() << ", the minimum is " << t_min;
        ++failures;
      }
    }
  }
  std::printf("%s: %d planned, %d refused, %d failures\n", std::string(to_string(kind)).c_str(), planned, refused,
              failures);
  EXPECT_EQ(failures, 0);
}

// `optimal` on a motor with viscous friction (κ = bT/J from 0.01 to 1000): every feasible move
// planned within the limits, ending at θ at rest, and costing no more copper than the
// frictionless optimum of the same move (it minimises that cost over a set holding it).
TEST(FrictionAwareProperty, plans_every_feasible_move_at_no_more_copper_than_the_frictionless_optimum) {
  std::mt19937_64 rng(joule::testing::test_seed("plan_property_friction"));
  const int n = cases_per_kind() / 5;
  int planned = 0, fallback = 0, failures = 0;
  double best_saving = 0.0;
  for (int i = 0; i < n && failures < 10; ++i) {
    const Move m = random_move(rng, Kind::kOptimal);
    Motor motor;
    motor.inertia_kg_m2 = log_uniform(rng, 1e-5, 1e-2);
    motor.resistance_ohm = 1.0;
    motor.torque_constant_nm_a = 0.1;
    const double t_min = minimum_duration(Kind::kOptimal, m.theta, m.limits).duration_s;
    const double T = t_min * (1.0 + (i % 10 == 0 ? 1e-12 : log_uniform(rng, 1e-6, 2.0)));
    motor.viscous_nm_s_rad = log_uniform(rng, 0.01, 1000.0) * motor.inertia_kg_m2 / T;
    auto describe = [&] {
      char buf[320];
      std::snprintf(buf, sizeof buf,
                    "case %d: --theta %.17g --duration %.17g --vmax %.17g --amax %.17g --jmax %.17g --inertia %.17g "
                    "--viscous %.17g",
                    i, m.theta, T, m.limits.velocity, m.limits.acceleration, m.limits.jerk, motor.inertia_kg_m2,
                    motor.viscous_nm_s_rad);
      return std::string(buf);
    };
    try {
      const Plan aware = plan_move(Kind::kOptimal, m.theta, T, m.limits, motor);
      const Plan plain = plan_move(Kind::kOptimal, m.theta, T, m.limits);
      const auto ok = holds(aware, m.theta, T, m.limits);
      const double e_aware = energy(aware.profile, motor).copper_j, e_plain = energy(plain.profile, motor).copper_j;
      if (!ok) {
        ADD_FAILURE() << describe() << ": " << ok.message();
        ++failures;
      } else if (!(e_aware <= e_plain * (1 + 1e-9))) {
        ADD_FAILURE() << describe() << ": copper " << e_aware << " J above the frictionless optimum's " << e_plain;
        ++failures;
      }
      fallback += (aware.notes & Plan::kViscousNotInShape) != 0;
      best_saving = std::max(best_saving, 1.0 - e_aware / e_plain);
      ++planned;
    } catch (const std::exception& e) {
      ADD_FAILURE() << describe() << ": refused a feasible move: " << e.what();
      ++failures;
    }
  }
  std::printf(
      "optimal with friction: %d planned (%d with the frictionless shape near the shortest duration), "
      "largest saving %.1f %%, %d failures\n",
      planned, fallback, best_saving * 100, failures);
  EXPECT_EQ(failures, 0);
}

INSTANTIATE_TEST_SUITE_P(Property, EveryKind, ::testing::ValuesIn(kAllKinds), [](const auto& param_info) {
  std::string s(to_string(param_info.param));
  for (char& c : s) c = c == '-' ? '_' : c;
  return s;
});

TEST(PlanEdges, planning_a_feasible_move_allocates_nothing) {
  std::mt19937_64 rng(joule::testing::test_seed("plan_property_allocations"));
  for (Kind kind : kAllKinds) {
    for (int i = 0; i < 300; ++i) {
      const Move m = random_move(rng, kind);
      const double T = minimum_duration(kind, m.theta, m.limits).duration_s * (1.0 + uniform(rng, 1e-12, 1.0));
      const long before = joule::testing::allocations();
      const Plan p = plan_move(kind, m.theta, T, m.limits);
      const long made = joule::testing::allocations() - before;
      ASSERT_EQ(made, 0) << to_string(kind) << " case " << i << " allocated " << made << " times";
      ASSERT_GT(p.profile.duration(), 0.0);
    }
  }
  // For the battery too, below ideal efficiencies (each timing costed from its profile, and
  // optimal's own shape refined by Newton's method on fixed-size matrices).
  Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.viscous_nm_s_rad = 1e-4;
  m.objective = Objective::kBattery;
  m.regen_efficiency = 0.3;
  m.motoring_efficiency = 0.9;
  for (Kind kind : kAllKinds) {
    const long before = joule::testing::allocations();
    const Plan p = plan_move(kind, 12.0, 0.4, {}, m);
    const long made = joule::testing::allocations() - before;
    EXPECT_EQ(made, 0) << to_string(kind) << " for the battery allocated " << made << " times";
    EXPECT_NE(p.notes & Plan::kBatteryObjective, 0U);
  }
}

TEST(PlanEdges, tiny_and_huge_moves_and_limits_six_decades_apart_are_planned_at_the_frontier_and_refused_below) {
  const std::array<Move, 6> moves{{
      {1e-9, {1.0, 10.0, 100.0}},
      {1e6, {1.0, 10.0, 100.0}},
      {3.0, {1e-3, 1e3, 1e6}},
      {3.0, {1e3, 1e-3, 1e3}},
      {3.0, {1e3, 1e6, 1e-3}},
      {-0.5, {1e6, 1.0, 1e6}},
  }};
  for (Kind kind : kAllKinds) {
    for (const Move& base : moves) {
      Move m = base;
      if (steps_acceleration(kind)) m.limits.jerk = Limits::kNone;
      SCOPED_TRACE(std::string(to_string(kind)) + " theta " + std::to_string(m.theta) + " limits " +
                   std::to_string(m.limits.velocity) + " " + std::to_string(m.limits.acceleration) + " " +
                   std::to_string(m.limits.jerk));
      const double t_min = minimum_duration(kind, m.theta, m.limits).duration_s;
      ASSERT_TRUE(std::isfinite(t_min) && t_min > 0.0) << t_min;
      for (double over : {1e-12, 1e-6, 0.5}) {
        const double T = t_min * (1 + over);
        Plan p;
        ASSERT_NO_THROW(p = plan_move(kind, m.theta, T, m.limits)) << over;
        EXPECT_TRUE(holds(p, m.theta, T, m.limits)) << over;
      }
      EXPECT_THROW(plan_move(kind, m.theta, t_min * (1 - 1e-9), m.limits), InfeasibleMove);
    }
  }
}

TEST(PlanEdges, the_two_moves_of_the_issue_are_planned) {
  const Limits a{1.1528241124158667, 16.495687124907317, 271.0086216675254};
  const Plan p = plan_move(Kind::kOptimal, 19.193284886833567, 19.504967445067148, a);
  EXPECT_TRUE(holds(p, 19.193284886833567, 19.504967445067148, a));
  const Limits b{0.8469306614945665, 11.82342845191151, 60.22961294128706};
  for (Kind k : {Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve, Kind::kOptimal}) {
    const Plan q = plan_move(k, 11.216890286749056, 16.82348946125498, b);
    EXPECT_TRUE(holds(q, 11.216890286749056, 16.82348946125498, b)) << to_string(k);
  }
}

TEST(PlanEdges, energy_optimal_durations_and_shared_durations_never_fail_on_feasible_moves) {
  std::mt19937_64 rng(joule::testing::test_seed("plan_property_duration"));
  int planned = 0;
  for (int i = 0; i < 300; ++i) {
    const Kind kind = kAllKinds[static_cast<std::size_t>(i) % kAllKinds.size()];
    std::array<AxisMove, 2> axes{};
    for (AxisMove& a : axes) {
      const Move m = random_move(rng, kind);
      a.kind = kind;
      a.theta_rad = m.theta;
      a.limits = m.limits;
      a.motor.inertia_kg_m2 = log_uniform(rng, 1e-5, 1e-2);
      a.motor.resistance_ohm = log_uniform(rng, 0.1, 5.0);
      a.motor.torque_constant_nm_a = log_uniform(rng, 0.02, 1.0);
      a.motor.standby_power_w = log_uniform(rng, 0.01, 10.0);
    }
    const double t_min = std::max(minimum_duration(kind, axes[0].theta_rad, axes[0].limits).duration_s,
                                  minimum_duration(kind, axes[1].theta_rad, axes[1].limits).duration_s);
    SCOPED_TRACE("case " + std::to_string(i));
    const MultiAxisPlan best = optimize_axes_duration(axes);
    EXPECT_GE(best.duration_s, t_min * (1 - 1e-12));
    const double deadline = t_min * (1 + uniform(rng, 1e-12, 0.2));
    const MultiAxisPlan bound = optimize_axes_duration(axes, deadline);
    EXPECT_LE(bound.duration_s, deadline * (1 + 1e-12));
    for (std::size_t k = 0; k < axes.size(); ++k) {
      EXPECT_TRUE(holds(bound.plans[k], axes[k].theta_rad, bound.duration_s, axes[k].limits));
    }
    EXPECT_NO_THROW(plan_axes(axes, t_min * (1 + 1e-12)));
    try {
      plan_axes(axes, t_min * (1 - 1e-9));
      ADD_FAILURE() << "a shared duration below the longest minimum was planned";
    } catch (const InfeasibleMove& e) {
      EXPECT_NEAR(e.minimum_duration_s(), t_min, 1e-12 * t_min);
    }
    EXPECT_THROW(optimize_axes_duration(axes, t_min * (1 - 1e-9)), InfeasibleMove);
    ++planned;
  }
  EXPECT_EQ(planned, 300);
}

}  // namespace
}  // namespace joule::profiles
