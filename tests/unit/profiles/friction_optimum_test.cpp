// SPDX-License-Identifier: Apache-2.0
// The energy optimum with viscous friction against an independent numerical optimisation: the
// same problem, min ∫α² + κ²∫ω² over a rest-to-rest move under v/a/j limits (θ = T = 1), as a
// discretised quadratic programme (α piecewise linear on a grid), solved by a primal-dual
// interior point method with Eigen's sparse LU. A grid move is a move, so the grid's optimum is
// never below the shape's (but for the velocity limit, checked at points); on 6000 intervals it
// is within 1e-6 above.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <tuple>
#include <vector>

#include "grid_qp.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/plan.hpp"
#include "joule/profiles/shape.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using testing::qp_optimum;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A grid function is a feasible move (its velocity limit is checked at the nodes and midpoints
// only), so the grid's optimum lies above the continuous one, by about 1e-7 at N = 6000 where
// the arcs' junctions fall inside intervals.
double grid_qp(double vn, double an, double jn, double kappa) {
  const int n = std::getenv("QP_N") ? std::atoi(std::getenv("QP_N")) : 6000;
  return qp_optimum(vn, an, jn, kappa, n);
}

double shape_cost(const OptimalShape& s, double kappa) {
  const ShapeMetrics m = measure_shape(std::span(s.pieces.data(), s.count));
  return m.m + kappa * kappa * m.w;
}

TEST(FrictionOptimum, without_limits_is_the_cosh_shape_of_the_notes) {
  for (double kappa : {1e-6, 1e-3, 0.1, 0.5, 1.0, 2.0, 5.0, 20.0, 100.0, 1000.0}) {
    const OptimalShape s = solve_friction_optimal_shape(kInf, kInf, kInf, kappa);
    ASSERT_TRUE(s.feasible) << kappa;
    // E = κ²/(1 − (2/κ)·tanh(κ/2)) (→ 12 + κ²·6/5 as κ → 0).
    const double exact =
        kappa < 1e-2 ? 12.0 + 1.2 * kappa * kappa : kappa * kappa / (1.0 - 2.0 / kappa * std::tanh(kappa / 2.0));
    EXPECT_NEAR(shape_cost(s, kappa), exact, 1e-12 * exact) << kappa;
    const ShapeMetrics m = measure_shape(std::span(s.pieces.data(), s.count));
    EXPECT_NEAR(m.end_position, 1.0, 1e-13);
    EXPECT_NEAR(m.end_velocity, 0.0, 1e-13);
  }
}

TEST(FrictionOptimum, the_interior_point_check_finds_the_known_optima) {
  // The checker checked: the frictionless optimum (exact) and the cosh shape.
  EXPECT_NEAR(grid_qp(kInf, kInf, kInf, 0.0), 12.0, 1e-8);
  EXPECT_NEAR(grid_qp(kInf, kInf, kInf, 3.0), 9.0 / (1.0 - 2.0 / 3.0 * std::tanh(1.5)), 1e-7);
  const OptimalShape j = solve_optimal_shape(kInf, kInf, 60.0);
  EXPECT_NEAR(grid_qp(kInf, kInf, 60.0, 0.0), shape_cost(j, 0.0), 1e-6 * shape_cost(j, 0.0));
}

TEST(FrictionOptimum, matches_a_discretised_qp_on_random_limits_to_1e_6) {
  std::mt19937_64 rng(joule::testing::test_seed("friction_optimum_qp"));
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  int compared = 0, refused = 0, misses = 0;
  double worst = 0.0;
  for (int k = 0; k < 24; ++k) {
    const double kappa = std::exp(uniform(std::log(0.05), std::log(500.0)));  // b·T/J
    const int which = k % 8;  // every subset of limits, each three times
    const double vn = which & 1 ? uniform(1.05, 2.0) : kInf;
    const double an = which & 2 ? uniform(4.2, 16.0) : kInf;
    const double jn = which & 4 ? uniform(30.0, 400.0) : kInf;
    const OptimalShape s = solve_friction_optimal_shape(vn, an, jn, kappa);
    if (!s.feasible) {
      ++refused;
      misses += solve_optimal_shape(vn, an, jn).feasible;
      std::printf("  κ %.17g vn %.17g an %.17g jn %.17g: no arc structure (frictionless feasible: %d)\n", kappa, vn, an,
                  jn, solve_optimal_shape(vn, an, jn).feasible);
      continue;
    }
    const ShapeMetrics m = measure_shape(std::span(s.pieces.data(), s.count));
    ASSERT_NEAR(m.end_position, 1.0, 1e-9);
    EXPECT_LE(m.peak_velocity, vn * (1 + 1e-9));
    EXPECT_LE(m.peak_acceleration, an * (1 + 1e-9));
    EXPECT_LE(m.peak_jerk, jn * (1 + 1e-9));
    const double mine = shape_cost(s, kappa), qp = grid_qp(vn, an, jn, kappa);
    const double rel = (mine - qp) / qp;
    std::printf("  κ %7.3f vn %-7.4g an %-7.4g jn %-7.4g: shape %.10f, QP %.10f (%+.1e)\n", kappa, vn, an, jn, mine, qp,
                rel);
    // No grid move does better (but for the velocity checked at points), and the grid's best is
    // within 1e-6 above.
    EXPECT_LE(rel, 1e-9) << "κ " << kappa << " vn " << vn << " an " << an << " jn " << jn;
    EXPECT_GE(rel, -1e-6) << "κ " << kappa << " vn " << vn << " an " << an << " jn " << jn;
    worst = std::max(worst, std::abs(rel));
    ++compared;
  }
  std::printf(
      "%d compared (worst %.1e), %d without an arc structure (%d of them feasible without friction: the "
      "planner falls back to the frictionless shape there)\n",
      compared, worst, refused, misses);
  EXPECT_GE(compared, 16);
  EXPECT_LE(misses, 3);
}

}  // namespace
}  // namespace joule::profiles
