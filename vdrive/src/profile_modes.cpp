// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/profile_modes.hpp"

#include <algorithm>
#include <cmath>

#include "joule/drives/cia402.hpp"

namespace joule::vdrive {

void ProfilePosition::follow(double motor_position_rad) noexcept {
  position_ = motor_position_rad;
  target_ = position_;
}

double ProfilePosition::step(std::uint16_t controlword, double target_rad, double origin_rad, const Parameters& p,
                             double period_s) noexcept {
  const bool bit4 = (controlword & drives::controlword::kNewSetpoint) != 0;
  if (bit4 && !prev_bit4_) {
    target_ = target_rad + ((controlword & drives::controlword::kRelative) != 0 ? position_ : origin_rad);
    velocity_ = 0.0;
    acknowledged_ = true;
  }
  if (!bit4) acknowledged_ = false;
  prev_bit4_ = bit4;
  const double T = period_s, amax = p.acceleration_rad_s2;
  const double left = target_ - position_;
  const double dir = left >= 0 ? 1.0 : -1.0;
  const double stop_v = std::sqrt(2.0 * amax * std::abs(left));  // the speed from which it can still stop
  const double want = dir * std::min(p.velocity_rad_s, stop_v);
  velocity_ += std::clamp(want - velocity_, -amax * T, amax * T);
  if (std::abs(left) <= std::abs(velocity_) * T) {
    position_ = target_;
    velocity_ = 0.0;
  } else {
    position_ += velocity_ * T;
  }
  return position_;
}

double ProfileVelocity::step(double target_rad_s, double acceleration_rad_s2, double period_s) noexcept {
  const double a = acceleration_rad_s2 * period_s;
  velocity_ += std::clamp(target_rad_s - velocity_, -a, a);
  return velocity_;
}

}  // namespace joule::vdrive
