// SPDX-License-Identifier: Apache-2.0
// The battery plan against an independent numerical optimum (issue 29, item 3): the least battery
// energy over every velocity profile on a fine time grid (piecewise linear velocity, 240
// intervals, the max in the objective smoothed and taken to its limit, Newton's method with the
// distance as its one constraint, solved with Eigen), on seeded random moves and motors without
// limits. At ideal efficiencies the plan is the exact optimum and meets the grid's to 0.3 %;
// below them the plan (the least of optimal's friction family and the kinds' families) is never
// below the grid's optimum, and how far above it is printed: what the exact battery optimum would
// still save.
#include <gtest/gtest.h>

#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;

// The battery energy of a piecewise linear velocity on the grid, with max(P, 0) smoothed by ε
// (ε = 0: exact), and its gradient and (tridiagonal) Hessian in the free node velocities.
struct Grid {
  const Motor& m;
  double theta, T;
  int n;  // intervals
  double h() const { return T / n; }

  // ∫ over each interval of f(P), by 6-point Gauss–Legendre on 4 sub-pieces: P is quadratic there,
  // and f has its kink where P turns negative (smoothed for ε > 0; with ε = 0 the kink costs the
  // quadrature about 1e-5 of the energy at 240 intervals).
  double value(const Eigen::VectorXd& v, double eps, Eigen::VectorXd* g, std::vector<Eigen::Matrix2d>* hess) const {
    static constexpr double x[6] = {-0.9324695142, -0.6612093865, -0.2386191861,
                                    0.2386191861,  0.6612093865,  0.9324695142};
    static constexpr double w[6] = {0.1713244924, 0.3607615730, 0.4679139346, 0.4679139346, 0.3607615730, 0.1713244924};
    const double K = m.torque_constant_nm_a, r = m.resistance_ohm, gear = m.gear_ratio;
    const double ca = m.inertia_kg_m2 * gear / K, cv = m.viscous_nm_s_rad * gear / K;
    const double c0 = m.constant_torque_nm * (theta >= 0 ? 1.0 : -1.0) / K;
    const double up = 1.0 / m.motoring_efficiency, down = m.regen_efficiency;
    const double H = h();
    double total = 0.0;
    if (g) g->setZero(n - 1);
    if (hess) hess->assign(static_cast<std::size_t>(n), Eigen::Matrix2d::Zero());
    for (int k = 0; k < n; ++k) {
      const double v0 = k == 0 ? 0.0 : v(k - 1), v1 = k == n - 1 ? 0.0 : v(k);
      const double a = (v1 - v0) / H;
      Eigen::Vector2d dg = Eigen::Vector2d::Zero();
      Eigen::Matrix2d dh = Eigen::Matrix2d::Zero();
      constexpr int kSub = 4;
      for (int s = 0; s < kSub; ++s) {
        const double lo = s * H / kSub, hi = (s + 1) * H / kSub;
        for (int q = 0; q < 6; ++q) {
          const double tau = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x[q], wq = 0.5 * (hi - lo) * w[q];
          const double vt = v0 + a * tau, om = gear * vt;
          const double i = ca * a + cv * vt + c0;
          const double P = r * i * i + K * i * om;
          double f, f1, f2;
          if (eps > 0.0) {
            const double z = P / eps, sp = z > 30 ? z : std::log1p(std::exp(z)), sg = 1.0 / (1.0 + std::exp(-z));
            f = down * P + (up - down) * eps * sp;
            f1 = down + (up - down) * sg;
            f2 = (up - down) * sg * (1.0 - sg) / eps;
          } else {
            f = P > 0 ? up * P : down * P;
            f1 = f2 = 0.0;
          }
          total += wq * f;
          if (!g && !hess) continue;
          const Eigen::Vector2d dv(1.0 - tau / H, tau / H), da(-1.0 / H, 1.0 / H);
          const Eigen::Vector2d di = ca * da + cv * dv;
          const Eigen::Vector2d dP = (2.0 * r * i + K * om) * di + K * i * gear * dv;
          const Eigen::Matrix2d d2P =
              2.0 * r * di * di.transpose() + K * gear * (di * dv.transpose() + dv * di.transpose());
          dg += wq * f1 * dP;
          dh += wq * (f2 * dP * dP.transpose() + f1 * d2P);
        }
      }
      if (g) {
        if (k > 0) (*g)(k - 1) += dg(0);
        if (k < n - 1) (*g)(k) += dg(1);
      }
      if (hess) (*hess)[static_cast<std::size_t>(k)] = dh;
    }
    return total;
  }

  // The least smoothed energy from `v` on the distance constraint h·Σv = θ; ε taken down tenfold
  // from a tenth of the power scale. Bounded: 12 stages of at most 60 Newton steps.
  Eigen::VectorXd solve(Eigen::VectorXd v, double power_scale) const {
    const int N = n - 1;
    const double H = h();
    for (double eps = 0.1 * power_scale; eps > 1e-7 * power_scale; eps /= 10.0) {
      for (int it = 0; it < 60; ++it) {
        Eigen::VectorXd g;
        std::vector<Eigen::Matrix2d> blocks;
        const double f0 = value(v, eps, &g, &blocks);
        double shift = 0.0;
        Eigen::VectorXd step;
        for (int attempt = 0; attempt < 30; ++attempt) {
          std::vector<Eigen::Triplet<double>> t;
          for (int k = 0; k < n; ++k) {
            const Eigen::Matrix2d& b = blocks[static_cast<std::size_t>(k)];
            const int i0 = k - 1, i1 = k;
            if (i0 >= 0) t.emplace_back(i0, i0, b(0, 0));
            if (i1 < N) t.emplace_back(i1, i1, b(1, 1));
            if (i0 >= 0 && i1 < N) {
              t.emplace_back(i0, i1, b(0, 1));
              t.emplace_back(i1, i0, b(1, 0));
            }
          }
          for (int k = 0; k < N; ++k) t.emplace_back(k, k, shift);
          Eigen::SparseMatrix<double> A(N, N);
          A.setFromTriplets(t.begin(), t.end());
          Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(A);
          if (ldlt.info() == Eigen::Success && (ldlt.vectorD().array() > 0.0).all()) {
            // Newton on the constraint: Δ = y1 − λ·y2 with h·Σ(v + Δ) = θ.
            const Eigen::VectorXd y1 = ldlt.solve(-g), y2 = ldlt.solve(Eigen::VectorXd::Ones(N));
            const double lambda = (H * (v.sum() + y1.sum()) - theta) / (H * y2.sum());
            step = y1 - lambda * y2;
            break;
          }
          shift = shift == 0.0 ? 1e-8 * (1.0 + std::abs(blocks[0](0, 0))) : shift * 10.0;
        }
        if (step.size() == 0) break;
        double t = 1.0, f1 = f0;
        for (int ls = 0; ls < 40; ++ls, t *= 0.5) {
          f1 = value(v + t * step, eps, nullptr, nullptr);
          if (f1 <= f0 + 1e-4 * t * g.dot(step)) break;
        }
        if (!(f1 <= f0)) break;
        v += t * step;
        if (std::abs(f0 - f1) <= 1e-14 * std::abs(f0) + 1e-18) break;
      }
    }
    return v;
  }
};

TEST(BatteryGrid, the_battery_plan_against_the_least_battery_energy_on_a_fine_grid) {
  const std::uint64_t seed = joule::testing::test_seed("battery_grid");
  std::mt19937_64 rng(seed);
  std::vector<double> gaps;
  double worst_ideal = 0.0;
  for (int trial = 0; trial < 12; ++trial) {
    Motor m;
    m.inertia_kg_m2 = log_uniform(rng, 3e-5, 3e-4);
    m.resistance_ohm = log_uniform(rng, 0.3, 3.0);
    m.torque_constant_nm_a = log_uniform(rng, 0.05, 0.2);
    m.viscous_nm_s_rad = trial % 3 == 0 ? 0.0 : log_uniform(rng, 1e-5, 3e-4);
    m.constant_torque_nm = trial % 2 == 0 ? 0.0 : log_uniform(rng, 1e-3, 0.02);
    m.objective = Objective::kBattery;
    const bool ideal = trial % 4 == 0;
    m.regen_efficiency = ideal ? 1.0 : std::array{0.0, 0.5, 0.8}[static_cast<std::size_t>(trial % 3)];
    m.motoring_efficiency = ideal ? 1.0 : uniform(rng, 0.8, 0.95);
    const double theta = log_uniform(rng, 2.0, 20.0), T = log_uniform(rng, 0.2, 1.5);
    const Plan plan = plan_move(Kind::kOptimal, theta, T, {}, m);
    const double planned = energy(plan.profile, m).battery_j;
    Grid grid{m, theta, T, 240};
    // The objective is not convex (P's τ·ω term; below full regeneration braking is nearly free):
    // two starts, the copper optimum's parabola and the plan's own profile, each scaled onto the
    // distance; the lower end point is the grid's optimum.
    const double scale =
        m.resistance_ohm * std::pow(m.inertia_kg_m2 * 6.0 * theta / (T * T * m.torque_constant_nm_a), 2);
    double best = std::numeric_limits<double>::infinity();
    for (int start = 0; start < 2; ++start) {
      Eigen::VectorXd v(grid.n - 1);
      for (int k = 1; k < grid.n; ++k) {
        const double s = static_cast<double>(k) / grid.n;
        v(k - 1) = start == 0 ? 6.0 * theta / T * s * (1.0 - s) : plan.profile.at(s * T).velocity;
      }
      v *= theta / (grid.h() * v.sum());
      v = grid.solve(v, scale);
      ASSERT_NEAR(grid.h() * v.sum(), theta, 1e-9 * theta);
      best = std::min(best, grid.value(v, 0.0, nullptr, nullptr));
    }
    const double gap = planned / best - 1.0;
    std::printf(
        "  %2d: %5.2f rad in %.3f s, eta_r %.1f eta_m %.2f b %.1e tau0 %.1e: plan %.6g J (%s), grid %.6g J, "
        "plan %+.2f %%\n",
        trial, theta, T, m.regen_efficiency, m.motoring_efficiency, m.viscous_nm_s_rad, m.constant_torque_nm, planned,
        std::string(to_string(plan.profile.kind())).c_str(), best, gap * 100);
    // The grid is a fine discretisation of every profile: the plan cannot be below its optimum by
    // more than its discretisation (0.3 %).
    EXPECT_GE(planned, best * (1.0 - 3e-3)) << trial;
    if (ideal) {
      worst_ideal = std::max(worst_ideal, std::abs(gap));
      EXPECT_LE(gap, 3e-3) << "at ideal efficiencies the plan is the exact optimum";
    } else {
      gaps.push_back(gap);
    }
  }
  std::sort(gaps.begin(), gaps.end());
  std::printf(
      "ideal efficiencies: plan within %.3f %% of the grid; below them the plan is above the grid's optimum "
      "by %.2f %% at the median, %.2f %% at most\n",
      worst_ideal * 100, gaps[gaps.size() / 2] * 100, gaps.back() * 100);
}

}  // namespace
}  // namespace joule::profiles
