// SPDX-License-Identifier: Apache-2.0
#include "arc.hpp"

#include <array>
#include <cmath>

namespace joule::profiles::detail {
namespace {

constexpr double kTwoSidedFrom = 0.5;  // k·d above which the exponentials are used

// sinh(y)/y, and (sinh(y) − y)/y³ by its series (|y| <= 0.5 here: 7 terms reach rounding).
double sinhc(double y) noexcept { return std::abs(y) < 1e-4 ? 1.0 + y * y / 6.0 : std::sinh(y) / y; }
double sinh_minus_y_over_y3(double y) noexcept {
  static constexpr std::array<double, 7> c{1.0 / 6,        1.0 / 120,        1.0 / 5040,         1.0 / 362880,
                                           1.0 / 39916800, 1.0 / 6227020800, 1.0 / 1307674368000};
  const double y2 = y * y;
  double s = 0.0;
  for (auto it = c.rbegin(); it != c.rend(); ++it) s = s * y2 + *it;
  return s;
}

// 8-point Gauss–Legendre on [0, d]: exact to rounding for the entire functions of a short arc.
template <typename F>
double gauss8(F&& f, double d) noexcept {
  static constexpr std::array<double, 4> x{0.1834346424956498, 0.5255324099163290, 0.7966664774136267,
                                           0.9602898564975363};
  static constexpr std::array<double, 4> w{0.3626837833783620, 0.3137066458778873, 0.2223810344533745,
                                           0.1012285362903763};
  const double h = d / 2.0;
  double s = 0.0;
  for (std::size_t i = 0; i < 4; ++i) s += w[i] * (f(h - h * x[i]) + f(h + h * x[i]));
  return s * h;
}

}  // namespace

Arc::Arc(double k, double d, double v0, double a0, double a1) noexcept
    : k_(k), d_(d), v0_(v0), a0_(a0), two_sided_(k * d > kTwoSidedFrom) {
  if (two_sided_) {
    e_ = std::exp(-k * d);
    const double den = -k * std::expm1(-2.0 * k * d);  // k(1 − E²)
    p_ = -(a0 - a1 * e_) / den;
    q_ = (a1 - a0 * e_) / den;
    w_inf_ = v0 - p_ - q_ * e_;
  } else {
    // α(d) = a0 cosh(kd) + j0 sinh(kd)/k.
    j0_ = (a1 - a0 * std::cosh(k * d)) / (d * sinhc(k * d));
  }
}

ArcState Arc::at(double tau) const noexcept {
  const double k = k_;
  if (two_sided_) {
    const double e1 = std::exp(-k * tau), e2 = std::exp(-k * (d_ - tau));
    return {w_inf_ * tau + p_ * -std::expm1(-k * tau) / k + q_ * (e2 - e_) / k, w_inf_ + p_ * e1 + q_ * e2,
            k * (q_ * e2 - p_ * e1), k * k * (p_ * e1 + q_ * e2)};
  }
  const double y = k * tau, ch = std::cosh(y);
  const double s1 = tau * sinhc(y);                                 // sinh(kτ)/k
  const double c2 = tau * tau / 2.0 * std::pow(sinhc(y / 2.0), 2);  // (cosh(kτ) − 1)/k²
  const double s3 = tau * tau * tau * sinh_minus_y_over_y3(y);      // (sinh(kτ) − kτ)/k³
  return {v0_ * tau + a0_ * c2 + j0_ * s3, v0_ + a0_ * s1 + j0_ * c2, a0_ * ch + j0_ * s1, j0_ * ch + a0_ * k * k * s1};
}

double Arc::acceleration_squared() const noexcept {
  if (two_sided_) {
    const double s = -std::expm1(-2.0 * k_ * d_) / (2.0 * k_);
    return k_ * k_ * ((p_ * p_ + q_ * q_) * s - 2.0 * p_ * q_ * d_ * e_);
  }
  return gauss8(
      [&](double t) {
        const double a = at(t).acceleration;
        return a * a;
      },
      d_);
}

double Arc::velocity_squared() const noexcept {
  if (two_sided_) {
    const double s = -std::expm1(-2.0 * k_ * d_) / (2.0 * k_), e1 = -std::expm1(-k_ * d_) / k_;
    return w_inf_ * w_inf_ * d_ + 2.0 * w_inf_ * (p_ + q_) * e1 + (p_ * p_ + q_ * q_) * s + 2.0 * p_ * q_ * d_ * e_;
  }
  return gauss8(
      [&](double t) {
        const double v = at(t).velocity;
        return v * v;
      },
      d_);
}

}  // namespace joule::profiles::detail
