// SPDX-License-Identifier: Apache-2.0
#pragma once
// An independent numerical optimum for the profile tests: min ∫α² + κ²∫ω² over a move of duration
// 1 under v/a/j limits, as a discretised quadratic programme (α piecewise linear on a grid)
// solved by a primal-dual interior point method with Eigen's sparse LU. Rest to rest over a
// travel of 1 by default; `GridBoundary` gives any start velocity and acceleration, end velocity
// and travel (the end acceleration is 0), in the same units.

#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <tuple>
#include <vector>

namespace joule::profiles::testing {

using Sparse = Eigen::SparseMatrix<double>;
using Vector = Eigen::VectorXd;

struct GridBoundary {
  double v0 = 0.0, a0 = 0.0, v1 = 0.0, travel = 1.0;
};

// The discretised problem: α piecewise linear on N equal intervals (its node values a_0..a_N),
// ω its exact integral (node values v_0..v_N, v_{i+1} = v_i + h(a_i + a_{i+1})/2), so ∫α², ∫ω²
// (3-point Gauss, exact for the quartic ω²) and the travel are exact for the grid function;
// the limits hold at the nodes (and ω at the midpoints too), the jerk on every interval. It is
// the same problem restricted to a grid, with none of the arc structure in it.
// Variables x = (v_0..v_N, a_0..a_N). Returns the optimal cost, NaN when the interior point
// method does not converge (infeasible limits).
inline double qp_optimum(double vn, double an, double jn, double kappa, int N, const GridBoundary& b = {}) {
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

  // Equalities E x = e: the boundary states (rest at both ends by default), the velocity as the integral of α, the
  // travel.
  std::vector<T> te;
  std::vector<double> e;
  auto eq_row = [&](std::initializer_list<std::pair<int, double>> terms, double value) {
    const int row = static_cast<int>(e.size());
    for (auto [c, v] : terms) te.emplace_back(row, c, v);
    e.push_back(value);
  };
  eq_row({{V(0), 1.0}}, b.v0);
  eq_row({{V(N), 1.0}}, b.v1);
  if (!std::isinf(jn)) {
    eq_row({{Aidx(0), 1.0}}, b.a0);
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
    e.push_back(b.travel);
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

}  // namespace joule::profiles::testing
