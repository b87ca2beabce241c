// SPDX-License-Identifier: Apache-2.0
// Plans from any state (from_state.hpp), on seeded random states over the ranges (v 0.5-10,
// a 1-50, j 5-500; |v0| <= V, |a0| <= 0.9 A; targets within ±20 rad; end velocity 0 or random):
// continuous at the start, exact at the end, within every limit, no more ∫α² than any other
// profile of the same family would need (the rest-to-rest optimum where the state is at rest),
// refused exactly below the shortest duration, and never unconverged.
// JOULE_PROPERTY_CASES sets the number of states (default 3 000).
#include "joule/profiles/from_state.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iomanip>
#include <vector>

#include "allocation_counter.hpp"
#include "grid_qp.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;

int cases() {
  if (const char* env = std::getenv("JOULE_PROPERTY_CASES")) return std::max(1, std::atoi(env));
  return 3000;
}

struct Case {
  MotionState start;
  Target target;
  Limits limits;
};

Case random_case(std::mt19937_64& rng) {
  Case c;
  c.limits = {log_uniform(rng, 0.5, 10.0), log_uniform(rng, 1.0, 50.0), log_uniform(rng, 5.0, 500.0)};
  c.start.velocity = uniform(rng, -1.0, 1.0) * c.limits.velocity;
  c.start.acceleration = uniform(rng, -0.9, 0.9) * c.limits.acceleration;
  c.target.position = uniform(rng, -20.0, 20.0);
  c.target.velocity = uniform(rng, 0, 1) < 0.5 ? 0.0 : uniform(rng, -1.0, 1.0) * c.limits.velocity;
  return c;
}

// Checks the plan's invariants; returns an empty string or what failed.
std::string check(const Case& c, const FromStatePlan& p, double T) {
  char b[256];
  const Profile& f = p.profile;
  if (std::abs(f.duration() - T) > 1e-9 * T) {
    std::snprintf(b, sizeof b, "duration %.12g, asked %.12g", f.duration(), T);
    return b;
  }
  const auto segs = f.segments();
  const Segment& first = segs.front();
  if (p.brake_s == 0.0 &&
      (std::abs(first.velocity - c.start.velocity) > 1e-12 * std::max(1.0, std::abs(c.start.velocity)) ||
       std::abs(first.acceleration - c.start.acceleration) > 1e-9 * std::max(1.0, std::abs(c.start.acceleration)))) {
    std::snprintf(b, sizeof b, "starts at v %.9g a %.9g, not v %.9g a %.9g", first.velocity, first.acceleration,
                  c.start.velocity, c.start.acceleration);
    return b;
  }
  const State end = segment_state(segs.back(), segs.back().duration_s);
  const double pscale = std::max({1.0, std::abs(c.target.position), c.limits.velocity * T});
  if (std::abs(end.position - c.target.position) > 1e-8 * pscale ||
      std::abs(end.velocity - c.target.velocity) > 1e-8 * std::max(1.0, c.limits.velocity) ||
      std::abs(end.acceleration) > 1e-8 * std::max(1.0, c.limits.acceleration)) {
    std::snprintf(b, sizeof b, "ends at p %.9g v %.9g a %.3g, not p %.9g v %.9g", end.position, end.velocity,
                  end.acceleration, c.target.position, c.target.velocity);
    return b;
  }
  // Continuity between segments and every limit, at the segments' ends and extrema.
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Segment& s = segs[i];
    const State e = segment_state(s, s.duration_s);
    if (i + 1 < segs.size()) {
      const Segment& n = segs[i + 1];
      if (std::abs(n.velocity - e.velocity) > 1e-9 * std::max(1.0, c.limits.velocity) ||
          std::abs(n.acceleration - e.acceleration) > 1e-7 * std::max(1.0, c.limits.acceleration)) {
        std::snprintf(b, sizeof b, "jumps at segment %zu: v %.9g -> %.9g, a %.9g -> %.9g", i, e.velocity, n.velocity,
                      e.acceleration, n.acceleration);
        return b;
      }
    }
    if (std::abs(s.jerk) > c.limits.jerk * (1.0 + 1e-9) ||
        std::abs(s.acceleration) > c.limits.acceleration * (1 + 1e-9) ||
        std::abs(e.acceleration) > c.limits.acceleration * (1 + 1e-9)) {
      std::snprintf(b, sizeof b, "segment %zu: a %.9g j %.9g beyond A %.9g J %.9g", i, s.acceleration, s.jerk,
                    c.limits.acceleration, c.limits.jerk);
      return b;
    }
  }
  // After the brake phase (an overshoot the jerk limit cannot avoid), within the velocity limit.
  for (const Segment& s : segs) {
    if (s.start_s < p.brake_s - 1e-12) continue;
    const State e = segment_state(s, s.duration_s);
    double peak = std::max(std::abs(s.velocity), std::abs(e.velocity));
    const double tau = s.jerk != 0.0 ? -s.acceleration / s.jerk : -1.0;
    if (tau > 0.0 && tau < s.duration_s) peak = std::max(peak, std::abs(segment_state(s, tau).velocity));
    if (peak > c.limits.velocity * (1.0 + 1e-9)) {
      std::snprintf(b, sizeof b, "velocity %.12g beyond V %.12g at %.6g s", peak, c.limits.velocity, s.start_s);
      return b;
    }
  }
  return {};
}

TEST(FromState, rest_to_rest_is_the_optimum_of_plan_move) {
  std::mt19937_64 rng(joule::testing::test_seed("FromState.rest_to_rest"));
  int compared = 0;
  for (int k = 0; k < 2000; ++k) {
    const double theta = log_uniform(rng, 0.1, 20.0) * (uniform(rng, 0, 1) < 0.5 ? -1.0 : 1.0);
    const Limits lim{log_uniform(rng, 0.5, 10.0), log_uniform(rng, 1.0, 50.0), log_uniform(rng, 5.0, 500.0)};
    const double T = time_optimal_duration(theta, lim) * uniform(rng, 1.01, 3.0);
    const Plan ref = plan_move(Kind::kOptimal, theta, T, lim);
    const FromStatePlan p = plan_from_state({}, {theta, 0.0}, T, lim);
    ASSERT_EQ(p.result, FromStateResult::kOk)
        << "theta " << theta << " T " << T << " V " << lim.velocity << " A " << lim.acceleration << " J " << lim.jerk;
    const double a = p.profile.integral_acceleration_squared(), r = ref.profile.integral_acceleration_squared();
    ASSERT_NEAR(a / r, 1.0, 1e-7) << "theta " << theta << " T " << T << " V " << lim.velocity << " A "
                                  << lim.acceleration << " J " << lim.jerk;
    ++compared;
  }
  EXPECT_EQ(compared, 2000);
}

TEST(FromState, random_states_end_exactly_within_every_limit) {
  std::mt19937_64 rng(joule::testing::test_seed("FromState.random_states"));
  const int n = cases();
  int planned = 0, infeasible = 0, cruising = 0, compared = 0, beyond_the_hour = 0;
  std::vector<double> scurve_ratios;
  for (int k = 0; k < n; ++k) {
    const Case c = random_case(rng);
    const double t_min = shortest_from_state(c.start, c.target, c.limits);
    if (!std::isfinite(t_min)) {
      // Beyond the search's hour: a state far outside its limits (case 800377 of the 10^6 run:
      // a0 0.89 A with J = 5 rad/s³ overshoots to 191 rad/s before it can brake, and coming back
      // at V = 0.57 rad/s takes 4069 s). Then the shortest is there with a longer horizon.
      const double beyond = shortest_from_state(c.start, c.target, c.limits, 0.0, 1e7);
      ASSERT_TRUE(std::isfinite(beyond) && beyond > 3600.0) << "case " << k << ": " << beyond;
      ++beyond_the_hour;
      uniform(rng, 1.0 + 1e-6, 3.0);  // the draw a duration takes, so the later cases stay the same
      continue;
    }
    const double T = t_min * uniform(rng, 1.0 + 1e-6, 3.0);
    const FromStatePlan p = plan_from_state(c.start, c.target, T, c.limits);
    ASSERT_NE(p.result, FromStateResult::kNoConvergence)
        << "case " << k << ": v0 " << c.start.velocity << " a0 " << c.start.acceleration << " to " << c.target.position
        << " at " << c.target.velocity << " in " << T << " (V " << c.limits.velocity << " A " << c.limits.acceleration
        << " J " << c.limits.jerk << ")";
    if (p.result != FromStateResult::kOk) {
      // A gap in the feasible durations: the next feasible one lies above, and plans.
      const double next = shortest_from_state(c.start, c.target, c.limits, T);
      ASSERT_GT(next, T) << "case " << k;
      ASSERT_EQ(plan_from_state(c.start, c.target, next * (1.0 + 1e-8), c.limits).result, FromStateResult::kOk)
          << "case " << k << " at " << next;
      if (++infeasible <= 5)
        std::printf("refused: v0 %.17g a0 %.17g to %.17g at %.17g in %.17g (shortest %.17g; V %.17g A %.17g J %.17g)\n",
                    c.start.velocity, c.start.acceleration, c.target.position, c.target.velocity, T, t_min,
                    c.limits.velocity, c.limits.acceleration, c.limits.jerk);
      continue;
    }
    ++planned;
    cruising += p.velocity_binds ? 1 : 0;
    const std::string why = check(c, p, T);
    ASSERT_TRUE(why.empty()) << "case " << k << ": " << why << std::setprecision(17) << " (v0 " << c.start.velocity
                             << " a0 " << c.start.acceleration << " to " << c.target.position << " at "
                             << c.target.velocity << " in " << T << ", V " << c.limits.velocity << " A "
                             << c.limits.acceleration << " J " << c.limits.jerk << ")";
    // Any other move within the limits costs at least as much: the optimum under tighter limits is
    // one of them (where it is feasible).
    const Limits tight{c.limits.velocity * 0.97, c.limits.acceleration * 0.9, c.limits.jerk * 0.9};
    const FromStatePlan q = plan_from_state(c.start, c.target, T, tight);
    if (q.result == FromStateResult::kOk && p.brake_s == 0.0 && q.brake_s == 0.0) {
      ++compared;
      ASSERT_GE(q.profile.integral_acceleration_squared(), p.profile.integral_acceleration_squared() * (1.0 - 1e-9))
          << "case " << k << ": a plan within tighter limits costs less";
    }
    // Never more copper than the s-curve (the time-optimal generators' double S) of the same
    // duration from the same state, where that family has one.
    const FromStatePlan sc = plan_scurve_from_state(c.start, c.target, T, c.limits);
    if (sc.result == FromStateResult::kOk && p.brake_s == 0.0) {
      const double ratio = sc.profile.integral_acceleration_squared() / p.profile.integral_acceleration_squared();
      ASSERT_GE(ratio, 1.0 - 1e-9) << "case " << k << ": the s-curve costs less";
      scurve_ratios.push_back(ratio);
    }
    // Just below the shortest duration: refused.
    if (k % 10 == 0) {
      EXPECT_NE(plan_from_state(c.start, c.target, t_min * (1.0 - 1e-6), c.limits).result, FromStateResult::kOk)
          << "case " << k << " below " << t_min;
    }
  }
  std::printf(
      "%d states: %d planned (%d cruising at the velocity limit), %d in a gap of the feasible durations, %d "
      "longer than an hour at the shortest; %d compared with a plan under tighter limits\n",
      n, planned, cruising, infeasible, beyond_the_hour, compared);
  std::sort(scurve_ratios.begin(), scurve_ratios.end());
  if (!scurve_ratios.empty()) {
    std::printf(
        "%zu compared with the s-curve of the same duration: its ∫α² is %.4g times the plan's at the "
        "median, %.6g at least\n",
        scurve_ratios.size(), scurve_ratios[scurve_ratios.size() / 2], scurve_ratios.front());
  }
  EXPECT_GT(compared, n / 2);
  EXPECT_GT(planned, n * 9 / 10);
  EXPECT_GT(scurve_ratios.size(), static_cast<std::size_t>(n / 4));
}

// The s-curve from a state: it starts in the state, ends exactly at the target at rest
// acceleration in the duration, within every limit; from rest to rest with no cruise it is the
// time-optimal double S.
TEST(FromState, the_s_curve_from_a_state_ends_exactly_within_every_limit) {
  std::mt19937_64 rng(joule::testing::test_seed("FromState.scurve"));
  int planned = 0;
  for (int k = 0; k < 1000; ++k) {
    const Case c = random_case(rng);
    const double t_min = shortest_from_state(c.start, c.target, c.limits);
    const double T = t_min * uniform(rng, 1.0 + 1e-6, 3.0);
    const FromStatePlan p = plan_scurve_from_state(c.start, c.target, T, c.limits);
    ASSERT_NE(p.result, FromStateResult::kBadInput) << k;
    if (p.result != FromStateResult::kOk) continue;
    ++planned;
    const Profile& f = p.profile;
    const double scale = std::max(1.0, std::abs(c.target.position));
    ASSERT_NEAR(f.duration(), T, 1e-9 * T) << k;
    ASSERT_NEAR(f.theta(), c.target.position, 1e-9 * scale) << k;
    ASSERT_NEAR(f.end_velocity(), c.target.velocity, 1e-9 * std::max(1.0, c.limits.velocity)) << k;
    ASSERT_NEAR(f.at(T * (1.0 - 1e-12)).acceleration, 0.0, 1e-6 * c.limits.acceleration) << k;
    ASSERT_NEAR(f.start_velocity(), c.start.velocity, 1e-12 * c.limits.velocity) << k;
    ASSERT_NEAR(f.start_acceleration(), c.start.acceleration, 1e-12 * c.limits.acceleration) << k;
    ASSERT_LE(f.peak_velocity(), c.limits.velocity * (1.0 + 1e-9)) << k;
    ASSERT_LE(f.peak_acceleration(), c.limits.acceleration * (1.0 + 1e-9)) << k;
    ASSERT_LE(f.peak_jerk(), c.limits.jerk * (1.0 + 1e-9)) << k;
  }
  std::printf("%d of 1000 random states have an s-curve at their random duration\n", planned);
  EXPECT_GT(planned, 500);
  // Rest to rest, 1 rad under V 10, A 2, J 8, at its shortest: the acceleration ramps for A/J =
  // 0.25 s, holds th, ramps back; v_peak = 0.5 + 2th, and with no cruise θ = v_peak·(0.5 + th) = 1:
  // 2th² + 1.5th − 0.75 = 0, T = 2·(0.5 + th).
  const Limits L{10.0, 2.0, 8.0};
  const double th = (-1.5 + std::sqrt(1.5 * 1.5 + 4.0 * 2.0 * 0.75)) / 4.0;
  const double T_min = 2.0 * (0.5 + th);
  const FromStatePlan at = plan_scurve_from_state({}, {1.0, 0.0}, T_min * (1.0 + 1e-9), L);
  ASSERT_EQ(at.result, FromStateResult::kOk);
  EXPECT_NEAR(at.profile.peak_acceleration(), 2.0, 1e-6);
  EXPECT_EQ(plan_scurve_from_state({}, {1.0, 0.0}, T_min * (1.0 - 1e-6), L).result, FromStateResult::kInfeasible);
  EXPECT_EQ(plan_scurve_from_state({}, {1.0, 0.0}, 1.0, Limits{}).result, FromStateResult::kBadInput);
}

// Velocity commands: the change ends exactly at the commanded velocity at rest acceleration, in
// the duration, within every limit; no plan that also fixes where it ends (the same end position)
// costs less; and velocity_change_duration() gives a feasible duration that a slightly shorter
// one is not (where it is the shortest).
TEST(FromState, velocity_changes_end_at_the_velocity_within_the_limits_with_the_least_copper) {
  std::mt19937_64 rng(joule::testing::test_seed("FromState.velocity_changes"));
  const int n = cases();
  int planned = 0, at_shortest = 0;
  for (int k = 0; k < n; ++k) {
    Case c = random_case(rng);
    const double v1 = uniform(rng, -1.0, 1.0) * c.limits.velocity;
    const double accel = uniform(rng, 0.1, 1.2) * c.limits.acceleration;
    const double T = velocity_change_duration(c.start, v1, accel, c.limits);
    ASSERT_TRUE(std::isfinite(T) && T > 0.0) << "case " << k;
    const FromStatePlan p = plan_velocity_change(c.start, v1, T, c.limits);
    ASSERT_EQ(p.result, FromStateResult::kOk)
        << "case " << k << ": v0 " << c.start.velocity << " a0 " << c.start.acceleration << " to " << v1 << " in " << T;
    ++planned;
    const auto segs = p.profile.segments();
    const State end = segment_state(segs.back(), segs.back().duration_s);
    c.target = {end.position, v1};  // the same end, with the position fixed: never cheaper
    const std::string why = check(c, p, T);
    ASSERT_TRUE(why.empty()) << "case " << k << ": " << why << std::setprecision(17) << " (v0 " << c.start.velocity
                             << " a0 " << c.start.acceleration << " to " << v1 << " in " << T << ", V "
                             << c.limits.velocity << " A " << c.limits.acceleration << " J " << c.limits.jerk << ")";
    const FromStatePlan fixed = plan_from_state(c.start, c.target, T, c.limits);
    if (fixed.result == FromStateResult::kOk && p.brake_s == 0.0) {
      ASSERT_LE(p.profile.integral_acceleration_squared(), fixed.profile.integral_acceleration_squared() * (1.0 + 1e-7))
          << "case " << k;
    }
    if (plan_velocity_change(c.start, v1, T * (1.0 - 1e-6), c.limits).result != FromStateResult::kOk) ++at_shortest;
  }
  std::printf("%d velocity changes planned, %d of them at the shortest feasible duration\n", planned, at_shortest);
  EXPECT_EQ(plan_velocity_change({}, 1e9, 1.0, {10.0, 10.0, 10.0}).result, FromStateResult::kBadInput);
  EXPECT_EQ(plan_velocity_change({}, 5.0, 0.01, {10.0, 10.0, 10.0}).result, FromStateResult::kInfeasible);
}

// Against an independent numerical optimum (grid_qp.hpp: the same problem on 1500 intervals, an
// interior point method): the grid never below the plan, and within 3e-4 above it (3.3e-5 on
// 3000 intervals over 16 states).
TEST(FromState, matches_a_discretised_qp_on_random_states) {
  std::mt19937_64 rng(joule::testing::test_seed("FromState.matches_a_discretised_qp"));
  int checked = 0;
  double worst = 0.0;
  for (int k = 0; k < 400 && checked < 8; ++k) {
    const Case c = random_case(rng);
    const double T = shortest_from_state(c.start, c.target, c.limits) * uniform(rng, 1.05, 2.5);
    const FromStatePlan p = plan_from_state(c.start, c.target, T, c.limits);
    if (p.result != FromStateResult::kOk || p.brake_s > 0.0) continue;
    const double T2 = T * T, T3 = T2 * T;
    const testing::GridBoundary b{c.start.velocity * T, c.start.acceleration * T2, c.target.velocity * T,
                                  c.target.position};
    const double grid =
        testing::qp_optimum(c.limits.velocity * T, c.limits.acceleration * T2, c.limits.jerk * T3, 0.0, 1500, b);
    if (std::isnan(grid)) continue;  // the grid's own limits at the nodes can be too tight
    const double plan = p.profile.integral_acceleration_squared() * T3;
    const double excess = grid / plan - 1.0;
    worst = std::max(worst, excess);
    EXPECT_GT(excess, -1e-7) << "case " << k << ": the grid finds less, " << grid << " against " << plan;
    EXPECT_LT(excess, 3e-4) << "case " << k << ": the grid finds more, " << grid << " against " << plan;
    ++checked;
  }
  std::printf("%d states against the grid: worst excess of the grid %.3g\n", checked, worst);
  EXPECT_GE(checked, 8);
}

TEST(FromState, plans_allocate_nothing) {
  const Limits lim{4.0, 20.0, 200.0};
  const long before = joule::testing::allocations();
  double sum = 0.0;
  for (int k = 0; k < 100; ++k) {
    const FromStatePlan p = plan_from_state({2.0, 5.0}, {3.0 + 0.01 * k, 0.0}, 2.5, lim);
    sum += p.profile.duration();
  }
  EXPECT_EQ(joule::testing::allocations() - before, 0);
  EXPECT_GT(sum, 0.0);
}

TEST(FromState, bad_input_is_refused) {
  const Limits lim{4.0, 20.0, 200.0};
  EXPECT_EQ(plan_from_state({NAN, 0.0}, {1.0, 0.0}, 1.0, lim).result, FromStateResult::kBadInput);
  EXPECT_EQ(plan_from_state({}, {1.0, 0.0}, 0.0, lim).result, FromStateResult::kBadInput);
  EXPECT_EQ(plan_from_state({}, {1.0, 5.0}, 1.0, lim).result, FromStateResult::kBadInput);  // |v1| > V
  EXPECT_EQ(plan_from_state({}, {1.0, 0.0}, 1.0, {4.0, -1.0, 200.0}).result, FromStateResult::kBadInput);
}

// Found by the 10^6-state run (cases 5628, 6840 and 261243 of seed 20261214). 5628: after a brake
// from a0 = 30 rad/s² at J = 8, a 300 s plan that cruises at −V. Pieces of nearly one jerk were merged on an absolute
// tolerance, and the merged cruise ran 5e-9 of V beyond the limit.
TEST(FromState, a_long_plan_after_a_brake_cruises_exactly_at_the_limit) {
  const MotionState s{0.29446628218450455, 30.21784828215198};
  const Target t{0.050251213164624886, -0.35069113122465795};
  const Limits L{0.90325856791759052, 48.77220168219857, 7.9756300472473622};
  const FromStatePlan p = plan_from_state(s, t, 675.57144579837916, L);
  ASSERT_EQ(p.result, FromStateResult::kOk);
  ASSERT_TRUE(p.velocity_binds);
  for (const Segment& g : p.profile.segments()) {
    if (g.start_s < p.brake_s) continue;
    EXPECT_LE(std::abs(g.velocity), L.velocity * (1.0 + 1e-12)) << g.start_s;
    EXPECT_LE(std::abs(segment_state(g, g.duration_s).velocity), L.velocity * (1.0 + 1e-12)) << g.start_s;
  }
  EXPECT_NEAR(p.profile.theta(), t.position, 1e-9);
  // Case 6840: a piece of 2e-7 s on the envelope's line came out at a jerk 4e-9 beyond J.
  const Limits L2{0.57761823820678204, 32.922309198865626, 92.439368250758577};
  const FromStatePlan q =
      plan_from_state({0.32765380242201991, 24.508318776150166}, {8.7054374592842052, 0.0}, 38.542562972580583, L2);
  ASSERT_EQ(q.result, FromStateResult::kOk);
  EXPECT_LE(q.profile.peak_jerk(), L2.jerk);
  // Case 261243: the cruise's nested search settled 1.0e-11 of the position off, just beyond its
  // tolerance: plans flickered over 2e-6 of the duration and looked like a gap.
  const MotionState s3{-0.46588257746875411, -11.677268140557002};
  const Target t3{-16.084419142755724, 0.18933175619475109};
  const Limits L3{0.50063705040713169, 35.862343614565489, 175.30068557613416};
  const double T3 = 55.765938143636447;
  EXPECT_EQ(plan_from_state(s3, t3, T3, L3).result, FromStateResult::kOk);
  for (int i = 0; i <= 40; ++i)
    EXPECT_EQ(plan_from_state(s3, t3, 56.933886453543096 * (1.0 + 5e-8 * i), L3).result, FromStateResult::kOk) << i;
  // Case 203049 of the 10^6-state run (after merges had to keep the acceleration continuous): the
  // last piece, 3e-10 s on the jerk line back to 0, came out 1.5e-6 beyond J by rounding.
  const Limits L4{0.69828492440389356, 4.3948534586659838, 105.1005821535711};
  const FromStatePlan r = plan_from_state({-0.61505018779957132, -3.0375744727777954},
                                          {-17.915786308810198, -0.596612597045446}, 29.017322011876445, L4);
  ASSERT_EQ(r.result, FromStateResult::kOk);
  EXPECT_LE(r.profile.peak_jerk(), L4.jerk);
  const Segment& last = r.profile.segments().back();
  EXPECT_NEAR(segment_state(last, last.duration_s).acceleration, 0.0, 1e-12 * L4.acceleration);
}

// Case 32148 of the 200 000-state run: the velocity change's crossing with the jerk line and the
// acceleration limit's 1.3e-8 s apart; merging the piece between them left a step of 2.4e-6
// rad/s² in the acceleration.
TEST(FromState, a_short_piece_at_another_jerk_is_not_merged_into_a_step) {
  const Limits L{4.1207103183787792, 23.66183617214887, 183.77845945742072};
  const MotionState s{-1.9539806890743152, 20.573628182332229};
  const FromStatePlan p = plan_velocity_change(s, -3.8956749198338874, 0.37142869430149139, L);
  ASSERT_EQ(p.result, FromStateResult::kOk);
  const auto segs = p.profile.segments();
  for (std::size_t i = 0; i + 1 < segs.size(); ++i) {
    const State e = segment_state(segs[i], segs[i].duration_s);
    EXPECT_NEAR(segs[i + 1].acceleration, e.acceleration, 1e-9 * L.acceleration) << i;
  }
}

// Without a jerk limit the cruise's nested searches missed short cruises and refused these moves
// as infeasible (about 2 % of random states with v and a limits only, over durations up to 20 s),
// though each has a plan well within its limits: Newton from the affine plan itself (a cruise of
// no length at its multiplier's zero) finds it.
TEST(FromState, without_a_jerk_limit_a_short_cruise_is_planned_not_refused) {
  const double none = Limits::kNone;
  const struct {
    MotionState start;
    Target target;
    double T;
    Limits limits;
  } cases[] = {
      {{-0.074575838240506856, 8.6872911391895009},
       {6.3542002255714465, -0.15260104663870186},
       14.479433620874534,
       {0.574792342260532, 23.93410508779689, none}},
      {{-0.31945667527006133, -4.6200545439350833},
       {-5.5606780428060247, -0.00047267392954229015},
       13.572135972222764,
       {0.54380334643552264, 6.9728386496071861, none}},
      {{0.24672721821389909, -0.4159172460809607},
       {7.1160268503986899, 0.0},
       17.174116308462512,
       {0.52034438151242413, 20.638050152939087, none}},
  };
  for (const auto& c : cases) {
    const FromStatePlan p = plan_from_state(c.start, c.target, c.T, c.limits);
    ASSERT_EQ(p.result, FromStateResult::kOk) << c.T;
    EXPECT_TRUE(p.velocity_binds);
    // Without a jerk limit the acceleration may step at the start: the velocity starts, the move
    // ends exactly, within the limits.
    const Profile& f = p.profile;
    EXPECT_NEAR(f.duration(), c.T, 1e-9 * c.T);
    EXPECT_DOUBLE_EQ(f.segments().front().velocity, c.start.velocity);
    const State end = f.at(c.T);
    EXPECT_NEAR(end.position, c.target.position, 1e-8 * std::abs(c.target.position));
    EXPECT_NEAR(end.velocity, c.target.velocity, 1e-9);
    EXPECT_LE(f.peak_velocity(), c.limits.velocity * (1.0 + 1e-9));
    EXPECT_LE(f.peak_acceleration(), c.limits.acceleration);
  }
}

TEST(FromState, an_overspeed_brakes_back_inside_first) {
  const Limits lim{2.0, 10.0, 100.0};
  const FromStatePlan p = plan_from_state({3.0, 4.0}, {6.0, 0.0}, 5.0, lim);  // above V, and accelerating
  ASSERT_EQ(p.result, FromStateResult::kOk);
  EXPECT_GT(p.brake_s, 0.0);
  const auto segs = p.profile.segments();
  EXPECT_DOUBLE_EQ(segs.front().velocity, 3.0);
  EXPECT_DOUBLE_EQ(segs.front().acceleration, 4.0);
  EXPECT_LE(std::abs(segs.front().jerk), 100.0);
  // After the brake, within the limit for good.
  for (double t = p.brake_s; t < p.profile.duration(); t += 1e-3) {
    ASSERT_LE(std::abs(p.profile.at(t).velocity), 2.0 * (1 + 1e-9)) << t;
  }
}

}  // namespace
}  // namespace joule::profiles
