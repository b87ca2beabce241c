// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/motor_model.hpp"

#include <algorithm>
#include <cmath>

namespace joule::vdrive {
namespace {

// ω(t) = w_inf + (w0 − w_inf)·e^(−k t) for k > 0, ω(t) = w0 + a t for k = 0.
struct Motion {
  double w0, a, k;
  double at(double t) const noexcept {
    if (k == 0.0) return w0 + a * t;
    const double w_inf = a / k;
    return w_inf + (w0 - w_inf) * std::exp(-k * t);
  }
  double integral(double t) const noexcept {  // ∫0^t ω
    if (k == 0.0) return w0 * t + a * t * t / 2.0;
    const double w_inf = a / k;
    return w_inf * t + (w0 - w_inf) * -std::expm1(-k * t) / k;
  }
  double integral_sq(double t) const noexcept {  // ∫0^t ω²
    if (k == 0.0) return w0 * w0 * t + w0 * a * t * t + a * a * t * t * t / 3.0;
    const double w_inf = a / k, d = w0 - w_inf;
    return w_inf * w_inf * t + 2.0 * w_inf * d * -std::expm1(-k * t) / k +
           d * d * -std::expm1(-2.0 * k * t) / (2.0 * k);
  }
  // The first time in (0, h) at which ω = target, or h when it does not get there.
  double time_to(double target, double h) const noexcept {
    if (k == 0.0) {
      if (a == 0.0) return h;
      const double t = (target - w0) / a;
      return t > 0.0 && t < h ? t : h;
    }
    const double w_inf = a / k;
    const double ratio = (target - w_inf) / (w0 - w_inf);
    if (!(ratio > 0.0) || ratio >= 1.0) return h;
    const double t = -std::log(ratio) / k;
    return t > 0.0 && t < h ? t : h;
  }
};

}  // namespace

void MotorModel::piece(double i, double h, int sign) noexcept {
  const double J = p_.inertia_kg_m2, K = p_.torque_constant_nm_a, r = p_.resistance_ohm;
  const double copper = r * i * i * h;
  energy_.copper_j += copper;
  if (sign == 0) {  // stuck: no motion, no mechanical work
    energy_.electrical_j += copper;
    energy_.electrical_noregen_j += copper;
    velocity_ = 0.0;
    return;
  }
  const Motion m{velocity_, (K * i - coulomb() * sign - p_.load_nm) / J, p_.viscous_nm_s_rad / J};
  const double w_int = m.integral(h);
  energy_.mechanical_j += K * i * w_int;
  energy_.electrical_j += copper + K * i * w_int;
  energy_.viscous_j += p_.viscous_nm_s_rad * m.integral_sq(h);
  energy_.coulomb_j += coulomb() * sign * w_int;
  energy_.load_j += p_.load_nm * w_int;
  // P(t) = r i² + K i ω(t) is monotone in t: split where it crosses zero, keep the positive part.
  if (i == 0.0) {
    // no power flows
  } else {
    const double w_zero = -r * i / K;
    const double tz = m.time_to(w_zero, h);
    const double first = r * i * i * tz + K * i * m.integral(tz);
    const double second = r * i * i * (h - tz) + K * i * (w_int - m.integral(tz));
    energy_.electrical_noregen_j += std::max(0.0, first) + std::max(0.0, second);
  }
  position_ += w_int;
  velocity_ = m.at(h);
}

void MotorModel::step(double current_a, double dt_s) noexcept {
  const double i = std::clamp(current_a, -p_.current_limit_a, p_.current_limit_a);
  current_ = i;
  const double drive = p_.torque_constant_nm_a * i - p_.load_nm;  // net torque without friction
  double left = dt_s;
  for (int pieces = 0; pieces < 4 && left > 0.0; ++pieces) {
    if (velocity_ == 0.0) {
      if (std::abs(drive) <= coulomb()) {  // stiction (or the brake) holds
        piece(i, left, 0);
        return;
      }
      const int sign = drive > 0.0 ? 1 : -1;
      piece(i, left, sign);
      // Started from rest in the direction of the net torque: it cannot reverse within the piece.
      return;
    }
    const int sign = velocity_ > 0.0 ? 1 : -1;
    const Motion m{velocity_, (p_.torque_constant_nm_a * i - coulomb() * sign - p_.load_nm) / p_.inertia_kg_m2,
                   p_.viscous_nm_s_rad / p_.inertia_kg_m2};
    const double tz = m.time_to(0.0, left);  // where the velocity would cross zero
    piece(i, tz, sign);
    left -= tz;
    if (left > 0.0) velocity_ = 0.0;  // it reached rest exactly: friction changes direction or sticks
  }
}

}  // namespace joule::vdrive
