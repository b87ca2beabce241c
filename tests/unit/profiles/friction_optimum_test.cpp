// SPDX-License-Identifier: Apache-2.0
// The energy optimum with viscous friction against an independent numerical optimisation: the
// same problem, min ∫α² + κ²∫ω² over a rest-to-rest move under v/a/j limits (θ = T = 1), as a
// discretised quadratic programme (α piecewise linear on a grid), solved by a primal-dual
// interior point method with Eigen's sparse LU. A grid move is a move, so the grid's optimum is
// never below the shape's (but for the velocity limit, checked at points); on 6000 intervals it
// is within 1e-6 above.
#include <gtest/gtest.h>

#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <tuple>
#include <vector>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/plan.hpp"
#include "joule/profiles/shape.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
using Sparse = Eigen::SparseMatrix<double>;
using Vector = Eigen::VectorXd;

// The discretised problem: α piecewise linear on N equal intervals (its node values a_0..a_N),
// ω its exact integral (node values v_0..v_N, v_{i+1} = v_i + h(a_i + a_{i+1})/2), so ∫α², ∫ω²
// (3-point Gauss, exact for the quartic ω²) and the travel are exact for the grid function;
// the limits hold at the nodes (and ω at the midpoints too), the jerk on every interval. It is
// the same problem restricted to a grid, with none of the arc structure in it.
// Variables x = (v_0..v_N, a_0..a_N). Returns the optimal cost, NaN when the interior point
// method does not converge (infeasible limits).
double qp_optimum(double vn, double an, double jn, double kappa, int N) {
  const int n = 2 * (N + 1);
  const double h = 1.0 / N;
  auto V = [](int i) { return i; };
  auto Aidx = [N](int i) { return N + 1 + i; };
  using T = Eigen::Triplet<double>;
  // Cost ½xᵀHx: per interval, ∫α² = h/3 (a_i² + a_i a_{i+1} + a_{i+1}²) and κ²∫ω² by Gauss at
  // three points, ω(τ) = v_i + a_i τ + (a_{i+1} − a_i) τ²/(2h).
  std::vector<T> th;
  constexpr double gx[3] = {-0.7745966692414834, 0.0, 0.7745966692414834};
  constexpr double gw[3] = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
  for (int i = 0; i < N; ++i) {
    const int ai = Aidx(i), aj = Aidx(i + 1), vi = V(i);
    for (auto [r, c, w] : {std::tuple{ai, ai, 2.0}, {aj, aj, 2.0}, {ai, aj, 1.0}, {aj, ai, 1.0}})
      th.emplace_back(r, c, 2.0 * h / 6.0 * w);  // the factor 2 of ½xᵀHx
    for (int q = 0; q < 3; ++q) {
      const double tau = h * (1.0 + gx[q]) / 2.0, w = gw[q] * h / 2.0;
      const double cv = 1.0, ca = tau - tau * tau / (2.0 * h),
                   cb = tau * tau / (2.0 * h);  // ω = v_i + ca a_i + cb a_{i+1}
      const int idx[3] = {vi, ai, aj};
      const double co[3] = {cv, ca, cb};
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) th.emplace_back(idx[r], idx[c], 2.0 * kappa * kappa * w * co[r] * co[c]);
    }
  }
  Sparse H(n, n);
  H.setFromTriplets(th.begin(), th.end());
  // Strong friction makes the cost κ² times larger: scaled back to order 1 there (the method's
  // tolerances are relative to it).
  const double cost_scale = kappa > 30.0 ? kappa * kappa : 1.0;
  H /= cost_scale;

  // Equalities E x = e: rest at both ends, the velocity as the integral of α, the travel.
  std::vector<T> te;
  std::vector<double> e;
  auto eq_row = [&](std::initializer_list<std::pair<int, double>> terms, double value) {
    const int row = static_cast<int>(e.size());
    for (auto [c, v] : terms) te.emplace_back(row, c, v);
    e.push_back(value);
  };
  eq_row({{V(0), 1.0}}, 0.0);
  eq_row({{V(N), 1.0}}, 0.0);
  if (!std::isinf(jn)) {
    eq_row({{Aidx(0), 1.0}}, 0.0);
    eq_row({{Aidx(N), 1.0}}, 0.0);
  }
  for (int i = 0; i < N; ++i)
    eq_row({{V(i + 1), 1.0}, {V(i), -1.0}, {Aidx(i), -h / 2.0}, {Aidx(i + 1), -h / 2.0}}, 0.0);
  {
    const int row = static_cast<int>(e.size());
    for (int i = 0; i < N; ++i) {  // ∫ω over the interval = h(v_i + v_{i+1})/2 − h²(a_{i+1} − a_i)/12
      te.emplace_back(row, V(i), h / 2.0);
      te.emplace_back(row, V(i + 1), h / 2.0);
      te.emplace_back(row, Aidx(i), h * h / 12.0);
      te.emplace_back(row, Aidx(i + 1), -h * h / 12.0);
    }
    e.push_back(1.0);
  }
  const int m = static_cast<int>(e.size());
  Sparse E(m, n);
  E.setFromTriplets(te.begin(), te.end());
  const Eigen::Map<const Vector> ev(e.data(), m);

  // Inequalities G x <= g, each row scaled to entries of order 1.
  std::vector<T> tg;
  std::vector<double> g;
  auto le_row = [&](std::initializer_list<std::pair<int, double>> terms, double bound) {
    for (double sign : {1.0, -1.0}) {
      const int row = static_cast<int>(g.size());
      for (auto [c, v] : terms) tg.emplace_back(row, c, sign * v);
      g.push_back(bound);
    }
  };
  for (int i = 0; i <= N; ++i) {
    if (!std::isinf(vn)) le_row({{V(i), 1.0}}, vn);
    if (!std::isinf(an)) le_row({{Aidx(i), 1.0}}, an);
    if (i < N && !std::isinf(vn))  // the midpoint: ω = (v_i + v_{i+1})/2 + h(a_i − a_{i+1})/8
      le_row({{V(i), 0.5}, {V(i + 1), 0.5}, {Aidx(i), h / 8.0}, {Aidx(i + 1), -h / 8.0}}, vn);
    if (i < N && !std::isinf(jn)) le_row({{Aidx(i + 1), 1.0}, {Aidx(i), -1.0}}, jn * h);
  }
  const int rows = static_cast<int>(g.size());
  Sparse G(rows, n);
  G.setFromTriplets(tg.begin(), tg.end());
  const Eigen::Map<const Vector> gv(g.data(), rows);
  const Sparse Gt = G.transpose(), Et = E.transpose();

  // Mehrotra's predictor–corrector on the KKT system [H + GᵀWG, Eᵀ; E, 0].
  Vector x = Vector::Zero(n), y = Vector::Zero(m), s = Vector::Ones(rows), z = Vector::Ones(rows);
  Eigen::SparseLU<Sparse> lu;
  bool analysed = false;
  for (int iter = 0; iter < 200; ++iter) {
    const Vector rd = H * x + Et * y + Gt * z;
    const Vector re = E * x - ev;
    const Vector ri = G * x + s - gv;
    const double mu = rows > 0 ? s.dot(z) / rows : 0.0;
    const double cost = 0.5 * x.dot(H * x);
    const double scale = 1.0 + (H * x).lpNorm<Eigen::Infinity>();
    if (std::getenv("QP_TRACE"))
      std::printf("    it %d cost %.12f rd %.2e re %.2e ri %.2e mu %.2e\n", iter, cost, rd.lpNorm<Eigen::Infinity>(),
                  re.lpNorm<Eigen::Infinity>(), rows ? ri.lpNorm<Eigen::Infinity>() : 0.0, mu);
    // The cost is what is compared: converged once the duality gap is far below 1e-6 of it.
    if (rd.lpNorm<Eigen::Infinity>() < 1e-6 * scale && re.lpNorm<Eigen::Infinity>() < 1e-12 &&
        (rows == 0 || (ri.lpNorm<Eigen::Infinity>() < 1e-12 && mu * rows < 1e-11 * (1.0 + cost)))) {
      return cost * cost_scale;
    }
    const Vector w = rows > 0 ? Vector(z.cwiseQuotient(s)) : Vector();
    Sparse K = H;
    if (rows > 0) K += Sparse(Gt * w.asDiagonal() * G);
    std::vector<T> tk;
    for (int c = 0; c < K.outerSize(); ++c)
      for (Sparse::InnerIterator it(K, c); it; ++it) tk.emplace_back(it.row(), it.col(), it.value());
    for (int c = 0; c < E.outerSize(); ++c)
      for (Sparse::InnerIterator it(E, c); it; ++it) {
        tk.emplace_back(n + it.row(), it.col(), it.value());
        tk.emplace_back(it.col(), n + it.row(), it.value());
      }
    Sparse KKT(n + m, n + m);
    KKT.setFromTriplets(tk.begin(), tk.end());
    if (!analysed) {
      // The KKT matrix is quasi-definite: diagonal pivots are stable and keep the fill-in of
      // its banded pattern (partial pivoting on the badly scaled rows of strong friction did not).
      lu.setPivotThreshold(0.0);
      lu.analyzePattern(KKT);
      analysed = true;
    }
    lu.factorize(KKT);
    if (lu.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
    // With Δs = −ri − GΔx and Δz = (comp − z∘Δs)/s:
    //   (H + GᵀWG)Δx + EᵀΔy = −rd − Gᵀ(W∘ri + comp/s),  EΔx = −re.
    auto direction = [&](const Vector& comp, Vector& dx, Vector& dy, Vector& ds, Vector& dz) {
      Vector rhs(n + m);
      rhs.head(n) = -rd;
      if (rows > 0) rhs.head(n) -= Gt * (w.cwiseProduct(ri) + comp.cwiseQuotient(s));
      rhs.tail(m) = -re;
      const Vector sol = lu.solve(rhs);
      dx = sol.head(n);
      dy = sol.tail(m);
      if (rows > 0) {
        ds = -ri - G * dx;
        dz = (comp - z.cwiseProduct(ds)).cwiseQuotient(s);
      }
    };
    auto step_to_boundary = [&](const Vector& v, const Vector& dv) {
      double a = 1.0;
      for (int i = 0; i < v.size(); ++i)
        if (dv[i] < 0.0) a = std::min(a, -v[i] / dv[i]);
      return a;
    };
    Vector dx, dy, ds, dz;
    if (rows == 0) {
      direction(Vector(), dx, dy, ds, dz);
      x += dx;
      y += dy;
      continue;
    }
    direction(-s.cwiseProduct(z), dx, dy, ds, dz);  // affine scaling
    const double a_aff = std::min(step_to_boundary(s, ds), step_to_boundary(z, dz));
    const double mu_aff = (s + a_aff * ds).dot(z + a_aff * dz) / rows;
    const double sigma = std::pow(mu_aff / mu, 3.0);
    direction(Vector::Constant(rows, sigma * mu) - s.cwiseProduct(z) - ds.cwiseProduct(dz), dx, dy, ds, dz);
    const double a = 0.99 * std::min(step_to_boundary(s, ds), step_to_boundary(z, dz));
    x += a * dx;
    y += a * dy;
    s += a * ds;
    z += a * dz;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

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
