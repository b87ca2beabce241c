// SPDX-License-Identifier: Apache-2.0
#pragma once
// The drive's own profile generators, as parts beside Homing: profile position (CiA 402 mode 1)
// and profile velocity (mode 3), stepped once a SYNC period in the motor's units (rad, rad/s,
// rad/s²). The drive's servo follows what they give.

#include <cstdint>

namespace joule::vdrive {

// Profile position: a new set-point on the rising edge of controlword bit 4 (absolute, or
// relative to where the generator is with bit 6), acknowledged in statusword bit 12 while bit 4
// stays high; a trapezoid to it at the profile velocity (0x6081) and acceleration (0x6083).
class ProfilePosition {
 public:
  struct Parameters {
    double velocity_rad_s = 0.0;       // 0x6081
    double acceleration_rad_s2 = 0.0;  // 0x6083
  };
  // Outside profile position, or not enabled: the generator sits where the motor is.
  void follow(double motor_position_rad) noexcept;
  // One period of `period_s`: `target_rad` is 0x607A in rad, `origin_rad` where the drive's
  // position 0 is in the motor's coordinate. The position the servo is to follow.
  double step(std::uint16_t controlword, double target_rad, double origin_rad, const Parameters& p,
              double period_s) noexcept;
  bool setpoint_acknowledged() const noexcept { return acknowledged_; }
  bool at_target() const noexcept { return position_ == target_; }

 private:
  bool prev_bit4_ = false;
  bool acknowledged_ = false;
  double target_ = 0.0, position_ = 0.0, velocity_ = 0.0;
};

// Profile velocity: a ramp to the target velocity (0x60FF) at the profile acceleration (0x6083).
class ProfileVelocity {
 public:
  void reset() noexcept { velocity_ = 0.0; }
  double step(double target_rad_s, double acceleration_rad_s2, double period_s) noexcept;

 private:
  double velocity_ = 0.0;
};

}  // namespace joule::vdrive
