// SPDX-License-Identifier: Apache-2.0
// Moves through timed waypoints (waypoints.hpp): the paper's optimum for one waypoint, every
// waypoint passed at its time with continuous velocity and acceleration, the least copper against
// an independent grid QP (α piecewise linear on a fine grid, the waypoints as equality
// constraints, solved as one KKT system with Eigen), refusals that name the limit, the waypoint
// and a shortest timing that is exact, free times that beat any nearby timing, no allocation.
#include <gtest/gtest.h>

#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "allocation_counter.hpp"
#include "joule/profiles/waypoints.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// min ∫α² + k²∫ω² over α piecewise linear on `n` equal intervals of [0, T], from rest at 0 to
// rest at the last waypoint, through each waypoint (its time on a node). Position and velocity
// are exact for the grid function, ω² by 3-point Gauss (exact for its quartic). Independent of
// the arcs: a plain equality-constrained QP, its KKT system solved by sparse LU.
double grid_optimum(const std::vector<Waypoint>& w, double k, int n) {
  const double T = w.back().at_s, h = T / n;
  const int m = n + 1;  // nodes
  auto P = [](int i) { return i; };
  auto V = [m](int i) { return m + i; };
  auto A = [m](int i) { return 2 * m + i; };
  const int vars = 3 * m;
  using Tr = Eigen::Triplet<double>;
  std::vector<Tr> kkt;
  constexpr double gx[3] = {-0.7745966692414834, 0.0, 0.7745966692414834};
  constexpr double gw[3] = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
  for (int i = 0; i < n; ++i) {
    const int ai = A(i), aj = A(i + 1);
    for (auto [r, c, x] : {std::tuple{ai, ai, 2.0}, {aj, aj, 2.0}, {ai, aj, 1.0}, {aj, ai, 1.0}})
      kkt.emplace_back(r, c, 2.0 * h / 6.0 * x);
    for (int q = 0; q < 3; ++q) {
      const double tau = h * (1.0 + gx[q]) / 2.0, wt = gw[q] * h / 2.0;
      const int idx[3] = {V(i), ai, aj};
      const double co[3] = {1.0, tau - tau * tau / (2.0 * h), tau * tau / (2.0 * h)};
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) kkt.emplace_back(idx[r], idx[c], 2.0 * k * k * wt * co[r] * co[c]);
    }
  }
  std::vector<double> rhs(static_cast<std::size_t>(vars), 0.0);
  int row = vars;
  auto eq = [&](std::initializer_list<std::pair<int, double>> terms, double value) {
    for (auto [c, x] : terms) {
      kkt.emplace_back(row, c, x);
      kkt.emplace_back(c, row, x);
    }
    rhs.push_back(value);
    ++row;
  };
  eq({{P(0), 1.0}}, 0.0);
  eq({{V(0), 1.0}}, 0.0);
  eq({{V(n), 1.0}}, 0.0);
  for (int i = 0; i < n; ++i) {
    eq({{V(i + 1), 1.0}, {V(i), -1.0}, {A(i), -h / 2.0}, {A(i + 1), -h / 2.0}}, 0.0);
    eq({{P(i + 1), 1.0}, {P(i), -1.0}, {V(i), -h}, {A(i), -h * h / 3.0}, {A(i + 1), -h * h / 6.0}}, 0.0);
  }
  for (const Waypoint& p : w) eq({{P(static_cast<int>(std::lround(p.at_s / h))), 1.0}}, p.position_rad);
  Eigen::SparseMatrix<double> K(row, row);
  K.setFromTriplets(kkt.begin(), kkt.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu(K);
  const Eigen::VectorXd x = lu.solve(Eigen::Map<const Eigen::VectorXd>(rhs.data(), row));
  // The cost ½xᵀHx of the primal part.
  Eigen::SparseMatrix<double> H = K.topLeftCorner(vars, vars);
  const Eigen::VectorXd xp = x.head(vars);
  return 0.5 * xp.dot(H * xp);
}

// Seeded random waypoints: 1-6, each interval 0.1-1 s on a grid of 1/100 s, positions within ±10 rad.
std::vector<Waypoint> random_waypoints(std::mt19937_64& rng) {
  std::uniform_int_distribution<int> count(1, 6), ticks(10, 100);
  std::uniform_real_distribution<double> pos(-10.0, 10.0);
  std::vector<Waypoint> w(static_cast<std::size_t>(count(rng)));
  int at = 0;
  for (Waypoint& p : w) {
    at += ticks(rng);
    p = {at / 100.0, pos(rng)};
  }
  return w;
}

TEST(Waypoints, one_waypoint_is_the_unlimited_optimum_with_and_without_friction) {
  const std::vector<Waypoint> w{{2.0, 6.0}};
  const WaypointPlan p = plan_waypoints(w, 0.0, Limits{});
  ASSERT_EQ(p.result, WaypointResult::kOk);
  EXPECT_NEAR(p.profile.m(), 12.0, 1e-12);  // the parabolic velocity: M = 12
  EXPECT_NEAR(p.profile.at(1.0).velocity, 1.5 * 6.0 / 2.0, 1e-12);
  for (double kappa : {0.1, 1.0, 5.0, 50.0}) {
    const double T = 2.0, k = kappa / T;
    const WaypointPlan f = plan_waypoints(w, k, Limits{});
    ASSERT_EQ(f.result, WaypointResult::kOk);
    // E = κ²/(1 − (2/κ)·tanh(κ/2)) in θ = T = 1 units (the notes), times θ²/T³.
    const double exact = kappa * kappa / (1.0 - 2.0 / kappa * std::tanh(kappa / 2.0)) * 36.0 / 8.0;
    EXPECT_NEAR(f.copper_integral, exact, 1e-9 * exact) << kappa;
  }
}

TEST(Waypoints, every_waypoint_is_passed_at_its_time_with_continuous_velocity_and_acceleration) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.passed"));
  std::uniform_real_distribution<double> friction(0.0, 20.0);
  for (int trial = 0; trial < 2000; ++trial) {
    const std::vector<Waypoint> w = random_waypoints(rng);
    const double k = trial % 2 == 0 ? 0.0 : friction(rng);
    const WaypointPlan p = plan_waypoints(w, k, Limits{});
    ASSERT_EQ(p.result, WaypointResult::kOk) << trial;
    double scale = 1.0;
    for (const Waypoint& q : w) scale = std::max(scale, std::abs(q.position_rad));
    for (std::size_t i = 0; i < w.size(); ++i) {
      const double t = w[i].at_s;
      EXPECT_NEAR(p.profile.at(t).position, w[i].position_rad, 1e-9 * scale) << trial << " waypoint " << i;
      if (i + 1 == w.size()) break;
      const State before = p.profile.at(t - 1e-9), after = p.profile.at(t + 1e-9);
      EXPECT_NEAR(before.velocity, after.velocity, 1e-5 * scale) << trial;
      EXPECT_NEAR(before.acceleration, after.acceleration, 1e-4 * scale * (1.0 + k * k)) << trial;
    }
    EXPECT_NEAR(p.profile.duration(), w.back().at_s, 1e-12);
    EXPECT_NEAR(p.profile.theta(), w.back().position_rad, 1e-9 * scale);
    EXPECT_NEAR(p.profile.end_velocity(), 0.0, 1e-9 * scale);
  }
}

TEST(Waypoints, the_copper_is_the_least_any_path_through_the_waypoints_has_by_a_grid_qp) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.grid_qp"));
  std::uniform_real_distribution<double> friction(0.1, 10.0);
  for (int trial = 0; trial < 40; ++trial) {
    const std::vector<Waypoint> w = random_waypoints(rng);
    const double k = trial % 2 == 0 ? 0.0 : friction(rng);
    const WaypointPlan p = plan_waypoints(w, k, Limits{});
    ASSERT_EQ(p.result, WaypointResult::kOk);
    const int n = static_cast<int>(std::lround(w.back().at_s * 100.0)) * 8;
    const double grid = grid_optimum(w, k, n);
    // Without friction the spline's α is on the grid (piecewise linear, knots on nodes): the
    // same optimum. With friction the grid's α is only close to the arcs: above them.
    if (k == 0.0) {
      EXPECT_NEAR(p.copper_integral, grid, 1e-7 * grid) << trial;
    } else {
      EXPECT_LE(p.copper_integral, grid * (1.0 + 1e-9)) << trial << " k " << k;
      EXPECT_GE(p.copper_integral, grid * (1.0 - 1e-3)) << trial << " k " << k;
    }
  }
}

TEST(Waypoints, a_limit_that_binds_is_named_with_its_waypoint_and_the_exact_shortest_timing) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.limits"));
  std::uniform_real_distribution<double> v(1.0, 40.0), a(5.0, 400.0), friction(0.0, 10.0);
  int refused = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::vector<Waypoint> w = random_waypoints(rng);
    Limits L;
    L.velocity = v(rng);
    L.acceleration = a(rng);
    const double k = trial % 2 == 0 ? 0.0 : friction(rng);
    const WaypointPlan p = plan_waypoints(w, k, L);
    if (p.result == WaypointResult::kOk) {
      EXPECT_LE(p.profile.peak_velocity(), L.velocity * (1 + 1e-9));
      EXPECT_LE(p.profile.peak_acceleration(), L.acceleration * (1 + 1e-9));
      continue;
    }
    ASSERT_EQ(p.result, WaypointResult::kInfeasible);
    ++refused;
    EXPECT_LT(p.binding_waypoint, w.size());
    EXPECT_TRUE(p.binding_limit == WaypointLimit::kVelocity || p.binding_limit == WaypointLimit::kAcceleration);
    ASSERT_GT(p.shortest_scale, 1.0);
    auto stretched = [&](double s) {
      std::vector<Waypoint> x = w;
      for (Waypoint& q : x) q.at_s *= s;
      return plan_waypoints(x, k, L).result;
    };
    EXPECT_EQ(stretched(p.shortest_scale * (1.0 + 1e-6)), WaypointResult::kOk) << trial;
    EXPECT_EQ(stretched(p.shortest_scale * (1.0 - 1e-4)), WaypointResult::kInfeasible) << trial;
  }
  std::printf("%d of 400 random waypoint moves refused, each at its exact shortest timing\n", refused);
  EXPECT_GT(refused, 50);
}

// The same grid QP with the jerk limit: α starts and ends at 0 and |α_(i+1) − α_i| <= J·h, solved
// by ADMM (the equalities exact in each step's KKT solve, the jerk's boxes by projection), a
// method that knows nothing of envelopes or multipliers. Returns ∫α² of the grid's solution.
double grid_optimum_jerk(const std::vector<Waypoint>& w, double jerk, int n, int iterations) {
  const double T = w.back().at_s, h = T / n;
  const int m = n + 1;
  auto P = [](int i) { return i; };
  auto V = [m](int i) { return m + i; };
  auto A = [m](int i) { return 2 * m + i; };
  const int vars = 3 * m;
  using Tr = Eigen::Triplet<double>;
  std::vector<Tr> hess, eqs;
  for (int i = 0; i < n; ++i) {
    const int ai = A(i), aj = A(i + 1);
    for (auto [r, c, x] : {std::tuple{ai, ai, 2.0}, {aj, aj, 2.0}, {ai, aj, 1.0}, {aj, ai, 1.0}})
      hess.emplace_back(r, c, h / 6.0 * x);  // ½xᵀHx = ½∫α²
  }
  std::vector<double> b;
  int row = 0;
  auto eq = [&](std::initializer_list<std::pair<int, double>> terms, double value) {
    for (auto [c, x] : terms) eqs.emplace_back(row, c, x);
    b.push_back(value);
    ++row;
  };
  eq({{P(0), 1.0}}, 0.0);
  eq({{V(0), 1.0}}, 0.0);
  eq({{V(n), 1.0}}, 0.0);
  eq({{A(0), 1.0}}, 0.0);
  eq({{A(n), 1.0}}, 0.0);
  for (int i = 0; i < n; ++i) {
    eq({{V(i + 1), 1.0}, {V(i), -1.0}, {A(i), -h / 2.0}, {A(i + 1), -h / 2.0}}, 0.0);
    eq({{P(i + 1), 1.0}, {P(i), -1.0}, {V(i), -h}, {A(i), -h * h / 3.0}, {A(i + 1), -h * h / 6.0}}, 0.0);
  }
  for (const Waypoint& p : w) eq({{P(static_cast<int>(std::lround(p.at_s / h))), 1.0}}, p.position_rad);
  const int neq = row;
  // C x = the jerk per step, boxed by ±J.
  std::vector<Tr> cs;
  for (int i = 0; i < n; ++i) {
    cs.emplace_back(i, A(i + 1), 1.0 / h);
    cs.emplace_back(i, A(i), -1.0 / h);
  }
  Eigen::SparseMatrix<double> H(vars, vars), E(neq, vars), C(n, vars);
  H.setFromTriplets(hess.begin(), hess.end());
  E.setFromTriplets(eqs.begin(), eqs.end());
  C.setFromTriplets(cs.begin(), cs.end());
  const double rho = 1e-4, sigma = 1e-8;
  // [H + σI + ρCᵀC, Eᵀ; E, 0]
  Eigen::SparseMatrix<double> top = H;
  top += Eigen::SparseMatrix<double>((rho * Eigen::SparseMatrix<double>(C.transpose() * C)));
  std::vector<Tr> k;
  for (int c = 0; c < top.outerSize(); ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(top, c); it; ++it)
      k.emplace_back(it.row(), it.col(), it.value());
  for (int i = 0; i < vars; ++i) k.emplace_back(i, i, sigma);
  for (int c = 0; c < E.outerSize(); ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(E, c); it; ++it) {
      k.emplace_back(vars + it.row(), it.col(), it.value());
      k.emplace_back(it.col(), vars + it.row(), it.value());
    }
  Eigen::SparseMatrix<double> K(vars + neq, vars + neq);
  K.setFromTriplets(k.begin(), k.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu(K);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(vars), z = Eigen::VectorXd::Zero(n), y = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd rhs(vars + neq);
  rhs.tail(neq) = Eigen::Map<const Eigen::VectorXd>(b.data(), neq);
  for (int it = 0; it < iterations; ++it) {
    rhs.head(vars) = sigma * x + C.transpose() * (rho * z - y);
    x = lu.solve(rhs).head(vars);
    const Eigen::VectorXd cx = C * x;
    z = (cx + y / rho).cwiseMax(-jerk).cwiseMin(jerk);
    y += rho * (cx - z);
  }
  const Eigen::VectorXd a = x.segment(2 * m, m);
  double sum = 0.0;
  for (int i = 0; i < n; ++i) sum += h / 3.0 * (a(i) * a(i) + a(i) * a(i + 1) + a(i + 1) * a(i + 1));
  return sum;
}

// Seeded random jerk limits, log-uniform over four decades around what random_waypoints needs.
double random_jerk(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> decade(2.0, 6.0);
  return std::pow(10.0, decade(rng));
}

TEST(Waypoints, with_a_jerk_limit_every_waypoint_is_passed_and_the_jerk_holds_everywhere) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.jerk"));
  std::uniform_real_distribution<double> friction(0.0, 20.0);
  int ok = 0, refused = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const std::vector<Waypoint> w = random_waypoints(rng);
    Limits L;
    L.jerk = random_jerk(rng);
    const double k = trial % 2 == 0 ? 0.0 : friction(rng);
    const WaypointPlan p = plan_waypoints(w, k, L);
    ASSERT_NE(p.result, WaypointResult::kInvalid) << trial;
    if (p.result == WaypointResult::kInfeasible) {
      ++refused;
      EXPECT_EQ(p.binding_limit, WaypointLimit::kJerk) << trial;
      EXPECT_LT(p.binding_waypoint, w.size()) << trial;
      EXPECT_GT(p.shortest_scale, 1.0) << trial;
      EXPECT_TRUE(std::isfinite(p.shortest_scale)) << trial;
      continue;
    }
    ++ok;
    double scale = 1.0;
    for (const Waypoint& q : w) scale = std::max(scale, std::abs(q.position_rad));
    for (const Waypoint& q : w) EXPECT_NEAR(p.profile.at(q.at_s).position, q.position_rad, 1e-9 * scale) << trial;
    EXPECT_LE(p.profile.peak_jerk(), L.jerk * (1.0 + 1e-9)) << trial;  // finite: no step anywhere
    EXPECT_NEAR(p.profile.start_acceleration(), 0.0, 1e-12) << trial;
    const State end = p.profile.at(w.back().at_s - 1e-12);
    EXPECT_NEAR(end.acceleration, 0.0, 1e-9 * L.jerk) << trial;
    EXPECT_NEAR(p.profile.end_velocity(), 0.0, 1e-9 * scale) << trial;
    EXPECT_NEAR(p.profile.theta(), w.back().position_rad, 1e-9 * scale) << trial;
    // Never less copper than the unlimited spline, and the same where the limit is far.
    const WaypointPlan free = plan_waypoints(w, k, Limits{});
    EXPECT_GE(p.copper_integral, free.copper_integral * (1.0 - 1e-9)) << trial;
  }
  std::printf("%d of 2000 random waypoint moves under random jerk limits planned, %d refused\n", ok, refused);
  EXPECT_GT(ok, 400);
  EXPECT_GT(refused, 200);
}

TEST(Waypoints, with_a_jerk_limit_the_copper_is_the_least_by_a_grid_qp_with_the_jerk_boxes) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.jerk_grid"));
  int compared = 0;
  for (int trial = 0; trial < 200 && compared < 8; ++trial) {
    std::vector<Waypoint> w = random_waypoints(rng);
    if (w.size() > 4 || w.back().at_s > 2.5) continue;
    Limits L;
    L.jerk = random_jerk(rng);
    const WaypointPlan p = plan_waypoints(w, 0.0, L);
    if (p.result != WaypointResult::kOk) continue;
    const WaypointPlan unlimited = plan_waypoints(w, 0.0, Limits{});
    if (p.copper_integral < unlimited.copper_integral * 1.01) continue;  // the limit must matter
    ++compared;
    const int n = static_cast<int>(std::lround(w.back().at_s * 100.0)) * 4;
    const double grid = grid_optimum_jerk(w, L.jerk, n, 4000);
    std::printf("jerk %.4g: plan %.9g, grid %.9g, unlimited %.9g\n", L.jerk, p.copper_integral, grid,
                unlimited.copper_integral);
    // The grid's α is one of the plans in the envelope (up to its discretisation): never less.
    EXPECT_LE(p.copper_integral, grid * (1.0 + 1e-4)) << trial;
    EXPECT_GE(p.copper_integral, grid * (1.0 - 2e-3)) << trial;
  }
  EXPECT_EQ(compared, 8);
}

TEST(Waypoints, a_binding_jerk_limit_names_its_waypoint_and_the_exact_shortest_timing) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.jerk_refused"));
  int refused = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<Waypoint> w = random_waypoints(rng);
    Limits L;
    L.jerk = random_jerk(rng);
    const WaypointPlan p = plan_waypoints(w, 0.0, L);
    if (p.result != WaypointResult::kInfeasible) continue;
    ++refused;
    auto stretched = [&](double s) {
      std::vector<Waypoint> x = w;
      for (Waypoint& q : x) q.at_s *= s;
      return plan_waypoints(x, 0.0, L).result;
    };
    EXPECT_EQ(stretched(p.shortest_scale * (1.0 + 1e-6)), WaypointResult::kOk) << trial;
    EXPECT_EQ(stretched(p.shortest_scale * (1.0 - 1e-4)), WaypointResult::kInfeasible) << trial;
  }
  std::printf("%d of 300 refused under a jerk limit, each at its exact shortest timing\n", refused);
  EXPECT_GT(refused, 30);
}

TEST(Waypoints, one_waypoint_under_a_loose_jerk_limit_tends_to_the_unlimited_optimum) {
  const std::vector<Waypoint> w{{2.0, 6.0}};
  double last = std::numeric_limits<double>::infinity();
  for (double jerk : {30.0, 100.0, 1e3, 1e4, 1e5, 1e6}) {
    Limits L;
    L.jerk = jerk;
    const WaypointPlan p = plan_waypoints(w, 0.0, L);
    ASSERT_EQ(p.result, WaypointResult::kOk) << jerk;
    EXPECT_GT(p.profile.m(), 12.0) << jerk;
    EXPECT_LT(p.profile.m(), last) << jerk;
    last = p.profile.m();
  }
  EXPECT_NEAR(last, 12.0, 1e-3);
  Limits tight;
  tight.jerk = 20.0;  // 6 rad in 2 s from rest to rest needs a jerk of at least 24 rad/s³ (a triangle of ramps)
  EXPECT_EQ(plan_waypoints(w, 0.0, tight).result, WaypointResult::kInfeasible);
}

TEST(Waypoints, bad_input_is_invalid) {
  const Limits none;
  EXPECT_EQ(plan_waypoints({}, 0.0, none).result, WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints(std::vector<Waypoint>{{0.0, 1.0}}, 0.0, none).result, WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints(std::vector<Waypoint>{{1.0, 1.0}, {1.0, 2.0}}, 0.0, none).result, WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints(std::vector<Waypoint>{{1.0, std::nan("")}}, 0.0, none).result, WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints(std::vector<Waypoint>{{kInf, 1.0}}, 0.0, none).result, WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints(std::vector<Waypoint>(kMaxWaypoints + 1, {1.0, 1.0}), 0.0, none).result,
            WaypointResult::kInvalid);
  EXPECT_EQ(plan_waypoints_free_times(std::vector<Waypoint>{{-1.0, 1.0}}, 0.0, none).result, WaypointResult::kInvalid);
}

TEST(Waypoints, free_times_cost_less_than_the_given_ones_and_than_any_nearby_timing) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.free_times"));
  std::uniform_real_distribution<double> friction(0.0, 10.0), nudge(-0.02, 0.02);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<Waypoint> w = random_waypoints(rng);
    const double k = trial % 2 == 0 ? 0.0 : friction(rng);
    const WaypointPlan fixed = plan_waypoints(w, k, Limits{});
    const WaypointPlan free = plan_waypoints_free_times(w, k, Limits{});
    ASSERT_EQ(free.result, WaypointResult::kOk);
    EXPECT_LE(free.copper_integral, fixed.copper_integral * (1.0 + 1e-9)) << trial;
    EXPECT_DOUBLE_EQ(free.times_s[w.size() - 1], w.back().at_s);
    // Nearby timings (each interior time moved by up to 2 % of the duration) cost more.
    for (int n = 0; n < 10 && w.size() > 1; ++n) {
      std::vector<Waypoint> x = w;
      for (std::size_t i = 0; i < x.size(); ++i) x[i].at_s = free.times_s[i];
      for (std::size_t i = 0; i + 1 < x.size(); ++i) {
        const double lo = i == 0 ? 0.0 : x[i - 1].at_s;
        x[i].at_s = std::clamp(x[i].at_s + nudge(rng) * w.back().at_s, lo + 1e-3, x[i + 1].at_s - 1e-3);
      }
      const WaypointPlan near = plan_waypoints(x, k, Limits{});
      if (near.result != WaypointResult::kOk) continue;
      EXPECT_GE(near.copper_integral, free.copper_integral * (1.0 - 1e-6)) << trial;
    }
  }
}

TEST(Waypoints, free_times_under_a_jerk_limit_are_never_refused_where_the_given_times_fit) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.free_times_jerk"));
  int fitted = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const std::vector<Waypoint> w = random_waypoints(rng);
    Limits L;
    L.jerk = random_jerk(rng);
    const WaypointPlan fixed = plan_waypoints(w, 0.0, L);
    const WaypointPlan free = plan_waypoints_free_times(w, 0.0, L);
    ASSERT_NE(free.result, WaypointResult::kInvalid) << trial;
    if (fixed.result != WaypointResult::kOk) continue;
    ++fitted;
    ASSERT_EQ(free.result, WaypointResult::kOk)
        << trial << ": " << w.size() << " waypoints, jerk " << L.jerk << ", limit " << to_string(free.binding_limit)
        << " at " << free.binding_waypoint << ", times " << free.times_s[0] << " " << free.times_s[1];
    EXPECT_LE(free.copper_integral, fixed.copper_integral * (1.0 + 1e-9)) << trial;
    EXPECT_LE(free.profile.peak_jerk(), L.jerk * (1.0 + 1e-9)) << trial;
  }
  std::printf("%d of 300 fitted at their times; free times fitted each with no more copper\n", fitted);
  EXPECT_GT(fitted, 100);
}

TEST(Waypoints, free_times_for_several_axes_cost_least_in_sum_and_follow_the_costliest_axis) {
  std::mt19937_64 rng(joule::testing::test_seed("Waypoints.free_times_axes"));
  std::uniform_real_distribution<double> friction(0.0, 10.0), weight(0.1, 10.0), pos(-10.0, 10.0), nudge(-0.02, 0.02);
  std::uniform_int_distribution<int> axes_count(2, 4);
  for (int trial = 0; trial < 60; ++trial) {
    const std::vector<Waypoint> first = random_waypoints(rng);
    const auto count = static_cast<std::size_t>(axes_count(rng));
    std::vector<std::vector<Waypoint>> w(count, first);
    std::vector<WaypointAxis> axes(count);
    for (std::size_t a = 0; a < count; ++a) {
      if (a > 0)
        for (Waypoint& q : w[a]) q.position_rad = pos(rng);
      axes[a] = {w[a], trial % 2 == 0 ? 0.0 : friction(rng), Limits{}, weight(rng)};
    }
    std::vector<WaypointPlan> free(count);
    ASSERT_TRUE(plan_waypoints_free_times(axes, free));
    auto summed = [&](const std::vector<double>& times) {
      double sum = 0.0;
      for (std::size_t a = 0; a < count; ++a) {
        std::vector<Waypoint> x = w[a];
        for (std::size_t i = 0; i < x.size(); ++i) x[i].at_s = times[i];
        const WaypointPlan p = plan_waypoints(x, axes[a].friction_rate_per_s, Limits{});
        if (p.result != WaypointResult::kOk) return kInf;
        sum += axes[a].copper_weight * p.copper_integral;
      }
      return sum;
    };
    std::vector<double> chosen(first.size()), given(first.size());
    double best = 0.0;
    for (std::size_t a = 0; a < count; ++a) {
      ASSERT_EQ(free[a].result, WaypointResult::kOk) << trial;
      best += axes[a].copper_weight * free[a].copper_integral;
      for (std::size_t i = 0; i < first.size(); ++i) EXPECT_DOUBLE_EQ(free[a].times_s[i], free[0].times_s[i]);
    }
    for (std::size_t i = 0; i < first.size(); ++i) {
      chosen[i] = free[0].times_s[i];
      given[i] = first[i].at_s;
    }
    EXPECT_NEAR(summed(chosen), best, 1e-9 * best) << trial;
    EXPECT_LE(best, summed(given) * (1.0 + 1e-9)) << trial;
    for (int k = 0; k < 10 && first.size() > 1; ++k) {
      std::vector<double> x = chosen;
      for (std::size_t i = 0; i + 1 < x.size(); ++i) {
        const double lo = i == 0 ? 0.0 : x[i - 1];
        x[i] = std::clamp(x[i] + nudge(rng) * first.back().at_s, lo + 1e-3, x[i + 1] - 1e-3);
      }
      EXPECT_GE(summed(x), best * (1.0 - 1e-6)) << trial;
    }
    // Axes whose paths are scaled copies of the first's (with its friction): whatever their
    // weights, the first's own best times are theirs too, and it costs what it costs alone.
    for (std::size_t a = 1; a < count; ++a) {
      const double c = pos(rng);
      for (std::size_t i = 0; i < first.size(); ++i) w[a][i].position_rad = c * first[i].position_rad;
      axes[a] = {w[a], axes[0].friction_rate_per_s, Limits{}, weight(rng)};
    }
    ASSERT_TRUE(plan_waypoints_free_times(axes, free));
    const WaypointPlan alone = plan_waypoints_free_times(w[0], axes[0].friction_rate_per_s, Limits{});
    EXPECT_NEAR(free[0].copper_integral, alone.copper_integral, 1e-6 * alone.copper_integral) << trial;
  }
  std::vector<WaypointPlan> one(1), two(2);
  const std::vector<Waypoint> a{{1.0, 1.0}, {2.0, 0.0}}, b{{1.0, 1.0}};
  EXPECT_FALSE(plan_waypoints_free_times(std::vector<WaypointAxis>{{a}, {b}}, two));
  EXPECT_FALSE(plan_waypoints_free_times(std::vector<WaypointAxis>{{a}, {a}}, one));
  EXPECT_FALSE(plan_waypoints_free_times(std::vector<WaypointAxis>{{a, 0.0, Limits{}, 0.0}}, one));
}

TEST(Waypoints, planning_allocates_nothing) {
  const std::vector<Waypoint> w{{0.5, 1.0}, {1.0, -2.0}, {1.7, 4.0}, {2.5, 0.0}};
  Limits L;
  L.velocity = 5.0;
  L.acceleration = 50.0;
  const long before = joule::testing::allocations();
  const WaypointPlan p = plan_waypoints(w, 2.0, L);
  const WaypointPlan f = plan_waypoints_free_times(w, 0.0, Limits{});
  Limits jerk;
  jerk.jerk = 2000.0;
  const WaypointPlan j = plan_waypoints(w, 0.0, jerk);
  jerk.jerk = 20.0;
  const WaypointPlan refused = plan_waypoints(w, 0.0, jerk);  // the bisection for its shortest timing
  EXPECT_EQ(joule::testing::allocations() - before, 0);
  EXPECT_EQ(j.result, WaypointResult::kOk);
  EXPECT_EQ(refused.result, WaypointResult::kInfeasible);
  EXPECT_NE(p.result, WaypointResult::kInvalid);
  EXPECT_EQ(f.result, WaypointResult::kOk);
}

}  // namespace
}  // namespace joule::profiles
