// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/stop_ramp.hpp"

#include <algorithm>
#include <cmath>

namespace joule::profiles {

RampState stop_ramp_step(const RampState& s, double deceleration, double jerk, double h) noexcept {
  const double A = deceleration, J = jerk;
  const double v = s.velocity, acc = s.acceleration;
  const double sign = v > 0 ? 1.0 : v < 0 ? -1.0 : 0.0;
  double target = -sign * A;
  if (std::isfinite(J)) target = -sign * std::min(A, std::sqrt(2.0 * J * std::abs(v)));
  const double step = std::isfinite(J) ? J * h : 1e300;
  double acc_next = acc + std::clamp(target - acc, -step, step);
  double v_next = v + 0.5 * (acc + acc_next) * h;
  if (sign == 0.0 || v_next * sign <= 0.0) {
    // At rest: the velocity stays at zero and what is left of the acceleration goes, within the
    // jerk limit from where it was (one or two periods).
    v_next = 0.0;
    acc_next = std::isfinite(J) ? std::clamp(0.0, acc - step, acc + step) : 0.0;
  }
  return {s.position + 0.5 * (v + v_next) * h, v_next, acc_next};
}

double stop_ramp_distance(const RampState& s, double deceleration, double jerk) noexcept {
  const double D = deceleration, J = jerk;
  const double dir = s.velocity > 0.0 || (s.velocity == 0.0 && s.acceleration > 0.0) ? 1.0 : -1.0;
  const double v = dir * s.velocity, a = dir * s.acceleration;  // the motion made positive
  if (!std::isfinite(J)) return dir * v * v / (2.0 * D);
  // Distance over a stretch of constant jerk j lasting t from velocity u and acceleration b.
  auto stretch = [](double u, double b, double j, double t) { return u * t + b * t * t / 2.0 + j * t * t * t / 6.0; };
  if (a < 0.0 && a * a / (2.0 * J) >= v) {  // at rest while the deceleration is still coming off
    const double t = (-a - std::sqrt(std::max(0.0, a * a - 2.0 * J * v))) / J;
    return dir * stretch(v, a, J, t);
  }
  const double peak = std::sqrt(v * J + a * a / 2.0);  // the deceleration that just brings it to rest
  if (peak <= D) {
    const double t1 = (a + peak) / J, t2 = peak / J;
    const double v1 = v + a * t1 - J * t1 * t1 / 2.0;
    return dir * (stretch(v, a, -J, t1) + stretch(v1, -peak, J, t2));
  }
  const double t1 = std::abs(a + D) / J, j1 = a > -D ? -J : J;
  const double v1 = v + a * t1 + j1 * t1 * t1 / 2.0;
  const double t3 = D / J, hold = std::max(0.0, (v1 - D * t3 / 2.0) / D);
  const double v2 = v1 - D * hold;
  return dir * (stretch(v, a, j1, t1) + stretch(v1, -D, 0.0, hold) + stretch(v2, -D, J, t3));
}

}  // namespace joule::profiles
