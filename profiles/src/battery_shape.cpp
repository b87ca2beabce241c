// SPDX-License-Identifier: Apache-2.0
#include "battery_shape.hpp"

#include <Eigen/Dense>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <cmath>

namespace joule::profiles::detail {
namespace {

constexpr int kKnots = kBatterySegments + 1;
constexpr int kStages = 8;  // the smoothing, from a tenth of the power scale down tenfold each
constexpr int kSteps = 30;  // Newton steps per stage at most
constexpr int kSub = 4;     // Gauss pieces per segment
constexpr std::array<double, 6> kX{-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                                   0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
constexpr std::array<double, 6> kW{0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                                   0.4679139345726910, 0.3607615730481386, 0.1713244923791704};

using Vec = Eigen::Matrix<double, kKnots, 1>;
using Mat = Eigen::Matrix<double, kKnots, kKnots>;

// The move of the positive distance θ: the knot accelerations as a linear map to the acceleration
// and the velocity at any instant, and the two constraints (at rest at T, at θ).
struct Shape {
  double T, h;
  std::array<Vec, kBatterySegments + 1> v_start{};  // the velocity at each segment's start, in x
  Eigen::Matrix<double, 2, kKnots> c;
  Shape(double theta, double duration) : T(duration), h(duration / kBatterySegments) {
    (void)theta;
    Vec position = Vec::Zero();
    v_start[0].setZero();
    for (int k = 0; k < kBatterySegments; ++k) {
      Vec next = v_start[static_cast<std::size_t>(k)];
      next(k) += h / 2.0;
      next(k + 1) += h / 2.0;
      position += h * v_start[static_cast<std::size_t>(k)];
      position(k) += h * h / 3.0;
      position(k + 1) += h * h / 6.0;
      v_start[static_cast<std::size_t>(k + 1)] = next;
    }
    c.row(0) = v_start[kBatterySegments].transpose();
    c.row(1) = position.transpose();
  }
  // α and β: a(τ) = αᵀx, v(τ) = βᵀx, τ into segment k.
  void at(int k, double tau, Vec& alpha, Vec& beta) const {
    alpha.setZero();
    alpha(k) = 1.0 - tau / h;
    alpha(k + 1) = tau / h;
    beta = v_start[static_cast<std::size_t>(k)];
    beta(k) += tau - tau * tau / (2.0 * h);
    beta(k + 1) += tau * tau / (2.0 * h);
  }
};

struct Objective {
  const Shape& shape;
  double ca, cv, c0, r, K, n, up, down;
  // The battery energy smoothed by ε (the max(P, 0) as ε·log(1 + e^(P/ε))), with its gradient
  // and Hessian in the knot accelerations when asked.
  double value(const Vec& x, double eps, Vec* g, Mat* H) const {
    double total = 0.0;
    if (g) g->setZero();
    if (H) H->setZero();
    Vec alpha, beta;
    for (int k = 0; k < kBatterySegments; ++k) {
      for (int s = 0; s < kSub; ++s) {
        const double lo = s * shape.h / kSub, hi = (s + 1) * shape.h / kSub;
        for (std::size_t q = 0; q < kX.size(); ++q) {
          const double tau = 0.5 * (lo + hi) + 0.5 * (hi - lo) * kX[q], w = 0.5 * (hi - lo) * kW[q];
          shape.at(k, tau, alpha, beta);
          const double a = alpha.dot(x), v = beta.dot(x);
          const double i = ca * a + cv * v + c0;
          const double P = r * i * i + K * n * i * v;
          const double z = P / eps;
          const double soft = z > 40.0 ? z : z < -40.0 ? std::exp(z) : std::log1p(std::exp(z));
          const double sig = z > 40.0 ? 1.0 : z < -40.0 ? std::exp(z) : 1.0 / (1.0 + std::exp(-z));
          total += w * (down * P + (up - down) * eps * soft);
          if (!g) continue;
          const double f1 = down + (up - down) * sig, f2 = (up - down) * sig * (1.0 - sig) / eps;
          const Vec di = ca * alpha + cv * beta;
          const Vec dP = (2.0 * r * i + K * n * v) * di + K * n * i * beta;
          *g += w * f1 * dP;
          if (H) {
            *H += w * (f2 * dP * dP.transpose() +
                       f1 * (2.0 * r * di * di.transpose() + K * n * (di * beta.transpose() + beta * di.transpose())));
          }
        }
      }
    }
    return total;
  }
};

}  // namespace

std::optional<Profile> refine_battery_shape(const Profile& start, const Motor& m, const Limits& limits) noexcept {
  const double theta = std::abs(start.theta()), T = start.duration();
  if (!(theta > 0.0) || !(T > 0.0) || limits.has_jerk() || !(m.resistance_ohm > 0.0)) return std::nullopt;
  const double sign = start.theta() >= 0.0 ? 1.0 : -1.0;
  const Shape shape(theta, T);
  const double K = m.torque_constant_nm_a, n = m.gear_ratio;
  const Objective f{
      shape, m.inertia_kg_m2 * n / K,     m.viscous_nm_s_rad * n / K, m.constant_torque_nm / K, m.resistance_ohm, K,
      n,     1.0 / m.motoring_efficiency, m.regen_efficiency};
  // The start: the plan's acceleration at the knots, projected onto the constraints.
  Vec x;
  for (int k = 0; k < kKnots; ++k) x(k) = sign * start.at(std::min(k * shape.h, T * (1.0 - 1e-12))).acceleration;
  const Eigen::Vector2d d(0.0, theta);
  const Eigen::Matrix2d cct = shape.c * shape.c.transpose();
  x -= shape.c.transpose() * cct.ldlt().solve(shape.c * x - d);
  // The constraints' null space: the last columns of the QR of their transpose (fixed sizes: no
  // allocation).
  constexpr int kFree = kKnots - 2;
  const Eigen::HouseholderQR<Eigen::Matrix<double, kKnots, 2>> qr(shape.c.transpose());
  const Eigen::Matrix<double, kKnots, kKnots> Q = qr.householderQ();
  const Eigen::Matrix<double, kKnots, kFree> Z = Q.rightCols<kFree>();
  double scale = 0.0;  // the power's size at the start
  for (int k = 0; k <= 200; ++k) {
    const State st = start.at(T * k / 200.0);
    const double i = f.ca * sign * st.acceleration + f.cv * sign * st.velocity + f.c0;
    scale = std::max(scale, std::abs(f.r * i * i + K * n * i * sign * st.velocity));
  }
  if (!(scale > 0.0) || !std::isfinite(scale)) return std::nullopt;
  double eps = 0.1 * scale;
  for (int stage = 0; stage < kStages; ++stage, eps /= 10.0) {
    for (int step = 0; step < kSteps; ++step) {
      Vec g;
      Mat H;
      const double f0 = f.value(x, eps, &g, &H);
      using Reduced = Eigen::Matrix<double, kFree, kFree>;
      const Eigen::Matrix<double, kFree, 1> gy = Z.transpose() * g;
      const Reduced Hy = Z.transpose() * H * Z;
      Eigen::Matrix<double, kFree, 1> dy;
      bool solved = false;
      double shift = 0.0;
      for (int attempt = 0; attempt < 40 && !solved; ++attempt) {
        const Eigen::LDLT<Reduced> ldlt(Hy + shift * Reduced::Identity());
        if (ldlt.info() == Eigen::Success && (ldlt.vectorD().array() > 0.0).all()) {
          dy = ldlt.solve(-gy);
          solved = true;
        }
        shift = shift == 0.0 ? 1e-10 * (1.0 + Hy.diagonal().cwiseAbs().maxCoeff()) : 10.0 * shift;
      }
      if (!solved) break;
      const Vec dx = Z * dy;
      const double slope = g.dot(dx);
      if (!(slope < 0.0)) break;
      double t = 1.0, f1 = f0;
      bool moved = false;
      for (int ls = 0; ls < 40; ++ls, t *= 0.5) {
        f1 = f.value(x + t * dx, eps, nullptr, nullptr);
        if (f1 <= f0 + 1e-4 * t * slope) {
          moved = true;
          break;
        }
      }
      if (!moved) break;
      x += t * dx;
      if (f0 - f1 <= 1e-13 * std::abs(f0)) break;
    }
  }
  if (!x.allFinite()) return std::nullopt;
  // The shape as constant-jerk segments, in the move's direction.
  std::array<Segment, kBatterySegments> segs{};
  double position = 0.0;
  for (int k = 0; k < kBatterySegments; ++k) {
    const double v0 = shape.v_start[static_cast<std::size_t>(k)].dot(x), a0 = x(k), j = (x(k + 1) - x(k)) / shape.h;
    segs[static_cast<std::size_t>(k)] = {k * shape.h, shape.h, sign * position, sign * v0, sign * a0, sign * j};
    position += v0 * shape.h + a0 * shape.h * shape.h / 2.0 + j * shape.h * shape.h * shape.h / 6.0;
  }
  const Profile p = Profile::from_segments(Kind::kOptimal, segs);
  const bool within = (!limits.has_velocity() || p.peak_velocity() <= limits.velocity * (1.0 + 1e-9)) &&
                      (!limits.has_acceleration() || p.peak_acceleration() <= limits.acceleration * (1.0 + 1e-9));
  if (!within || std::abs(p.theta() - start.theta()) > 1e-9 * theta || std::abs(p.end_velocity()) > 1e-9 * theta / T)
    return std::nullopt;
  if (!(energy(p, m).battery_j < energy(start, m).battery_j)) return std::nullopt;
  return p;
}

}  // namespace joule::profiles::detail
