// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/energy.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "joule/profiles/scalar_search.hpp"

namespace joule::profiles {
namespace {

std::string range_error(const char* name, double value, const char* range) {
  char buffer[160];
  std::snprintf(buffer, sizeof buffer, "motor %s = %g is outside %s", name, value, range);
  return buffer;
}

// 5-point Gauss–Legendre on [a, b]: exact for the quartic electrical power of a segment.
template <typename F>
double gauss5(F&& f, double a, double b) {
  static constexpr std::array<double, 5> x{0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640,
                                           0.9061798459386640};
  static constexpr std::array<double, 5> w{0.5688888888888889, 0.4786286704993665, 0.4786286704993665,
                                           0.2369268850561891, 0.2369268850561891};
  const double h = (b - a) / 2.0, m = (a + b) / 2.0;
  double s = 0.0;
  for (std::size_t i = 0; i < 5; ++i) s += w[i] * f(m + h * x[i]);
  return s * h;
}

}  // namespace

std::string Motor::validate() const {
  if (!(inertia_kg_m2 >= 0.0) || !std::isfinite(inertia_kg_m2))
    return range_error("inertia", inertia_kg_m2, "0 <= J (kg m^2)");
  if (!(resistance_ohm >= 0.0) || !std::isfinite(resistance_ohm))
    return range_error("resistance", resistance_ohm, "0 <= r (ohm)");
  if (!(torque_constant_nm_a > 0.0) || !std::isfinite(torque_constant_nm_a)) {
    return range_error("torque_constant", torque_constant_nm_a, "0 < K_M (N m/A)");
  }
  if (!(viscous_nm_s_rad >= 0.0) || !std::isfinite(viscous_nm_s_rad))
    return range_error("viscous", viscous_nm_s_rad, "0 <= b (N m s/rad)");
  if (!(constant_torque_nm >= 0.0) || !std::isfinite(constant_torque_nm)) {
    return range_error("constant_torque", constant_torque_nm, "0 <= tau0 (N m)");
  }
  if (!(gear_ratio > 0.0) || !std::isfinite(gear_ratio)) return range_error("gear_ratio", gear_ratio, "0 < n");
  if (!(standby_power_w >= 0.0) || !std::isfinite(standby_power_w))
    return range_error("standby_power", standby_power_w, "0 <= P0 (W)");
  if (!(regen_efficiency >= 0.0 && regen_efficiency <= 1.0))
    return range_error("regen_efficiency", regen_efficiency, "0 <= regen_efficiency <= 1");
  if (!(motoring_efficiency > 0.0 && motoring_efficiency <= 1.0))
    return range_error("motoring_efficiency", motoring_efficiency, "0 < motoring_efficiency <= 1");
  return {};
}

Energy energy(const Profile& profile, const Motor& motor) noexcept {
  Energy e;
  const double T = profile.duration();
  e.standby_j = motor.standby_power_w * T;
  const double theta = profile.theta();
  if (theta == 0.0) return e;
  const double n = motor.gear_ratio, J = motor.inertia_kg_m2, b = motor.viscous_nm_s_rad;
  const double tau0 = motor.constant_torque_nm, K = motor.torque_constant_nm_a, r = motor.resistance_ohm;
  const double aa = profile.integral_acceleration_squared(), ww = profile.integral_velocity_squared();
  const double travel_m = n * std::abs(theta);
  e.copper_j = r / (K * K) * (J * J * n * n * aa + b * b * n * n * ww + tau0 * tau0 * T + 2.0 * b * tau0 * travel_m);
  e.mechanical_j = b * n * n * ww + tau0 * travel_m;
  e.electrical_j = e.copper_j + e.mechanical_j;

  const double sign = theta > 0.0 ? 1.0 : -1.0;
  double noregen = 0.0;
  for (const Segment& s : profile.segments()) {
    auto power = [&](double tau) {
      const State q = segment_state(s, tau);
      const double i = (J * n * q.acceleration + b * n * q.velocity + tau0 * sign) / K;
      return r * i * i + K * i * n * q.velocity;
    };
    auto positive = [&](double tau) { return std::max(0.0, power(tau)); };
    // An arc's exponentials change by e per 1/rate: pieces short enough to integrate them.
    const int kPieces = static_cast<int>(std::clamp(std::ceil(2.0 * s.rate * s.duration_s), 64.0, 4096.0));
    const double h = s.duration_s / kPieces;
    for (int k = 0; k < kPieces; ++k) {
      const double lo = k * h, hi = (k + 1) * h;
      const double p_lo = power(lo), p_hi = power(hi);
      if ((p_lo > 0.0) != (p_hi > 0.0) && p_lo != 0.0 && p_hi != 0.0) {
        const double root = find_root(power, lo, hi, 1e-15 * (1.0 + hi)).x;
        noregen += gauss5(positive, lo, root) + gauss5(positive, root, hi);
      } else {
        noregen += gauss5(positive, lo, hi);
      }
    }
  }
  e.electrical_noregen_j = noregen;
  e.battery_j = noregen / motor.motoring_efficiency + motor.regen_efficiency * (e.electrical_j - noregen);
  return e;
}

double electrical_power_w(const Profile& profile, const Motor& motor, double t_s) noexcept {
  if (!(t_s >= 0.0 && t_s < profile.duration()) || profile.theta() == 0.0) return 0.0;
  const State q = profile.at(t_s);
  const double n = motor.gear_ratio, K = motor.torque_constant_nm_a;
  const double sign = profile.theta() > 0.0 ? 1.0 : -1.0;
  const double i = (motor.inertia_kg_m2 * n * q.acceleration + motor.viscous_nm_s_rad * n * q.velocity +
                    motor.constant_torque_nm * sign) /
                   K;
  return motor.resistance_ohm * i * i + K * i * n * q.velocity;
}

SupplyEnergy supply_energy(std::span<const SupplyAxis> axes, const Supply& supply, double duration_s,
                           int pieces) noexcept {
  SupplyEnergy out;
  for (const SupplyAxis& a : axes) out.axes_battery_j += energy(*a.profile, *a.motor).battery_j;
  if (!(duration_s > 0.0) || pieces < 1) return out;
  auto power = [&](double t) {
    double p = 0.0;
    for (const SupplyAxis& a : axes) p += electrical_power_w(*a.profile, *a.motor, t);
    return p;
  };
  auto positive = [&](double t) { return std::max(0.0, power(t)); };
  auto negative = [&](double t) { return std::max(0.0, -power(t)); };
  double drawn = 0.0, braking = 0.0;
  const double h = duration_s / pieces;
  for (int k = 0; k < pieces; ++k) {
    const double lo = k * h, hi = k + 1 == pieces ? duration_s : (k + 1) * h;
    const double p_lo = power(lo), p_hi = power(hi - 1e-12 * h);
    if ((p_lo > 0.0) != (p_hi > 0.0) && p_lo != 0.0 && p_hi != 0.0) {
      const double root = find_root(power, lo, hi - 1e-12 * h, 1e-15 * (1.0 + hi)).x;
      drawn += gauss5(positive, lo, root) + gauss5(positive, root, hi);
      braking += gauss5(negative, lo, root) + gauss5(negative, root, hi);
    } else {
      drawn += gauss5(positive, lo, hi);
      braking += gauss5(negative, lo, hi);
    }
  }
  out.drawn_j = drawn;
  out.returned_j = supply.brake_resistor ? 0.0 : supply.regen_efficiency * braking;
  out.burnt_j = supply.brake_resistor ? braking : 0.0;
  out.battery_j = drawn / supply.motoring_efficiency - out.returned_j;
  return out;
}

double objective_j(const Energy& e, const Motor& motor) noexcept {
  return motor.objective == Objective::kBattery ? e.battery_j + e.standby_j : e.total_j();
}

double paper_copper_j(const Profile& profile, const Motor& motor) noexcept {
  const double K = motor.torque_constant_nm_a, J = motor.inertia_kg_m2, n = motor.gear_ratio;
  return motor.resistance_ohm / (K * K) * J * J * n * n * profile.integral_acceleration_squared();
}

}  // namespace joule::profiles
