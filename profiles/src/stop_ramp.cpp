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

}  // namespace joule::profiles
