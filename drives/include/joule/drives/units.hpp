// SPDX-License-Identifier: Apache-2.0
#pragma once
// Conversion between SI units at the axis (rad, rad/s, A) and a CiA 402 drive's units: position
// in encoder increments at the motor, velocity in increments per second times a factor, current
// and torque in per mille of the rated values (0x6075 in mA, 0x6076 in mN·m). Real-time safe:
// noexcept, and a value that does not fit the drive's integer is refused, never wrapped.

#include <cstdint>
#include <string>

namespace joule::drives {

struct DriveUnits {
  double increments_per_revolution = 4096.0;  // encoder increments per motor revolution
  double gear_ratio = 1.0;                    // motor revolutions per axis revolution
  double velocity_factor = 1.0;               // drive velocity units per (increment/s)
  double rated_current_a = 1.0;               // 0x6075 / 1000
  double rated_torque_nm = 1.0;               // 0x6076 / 1000

  // Empty when usable, else which field is wrong.
  std::string validate() const;

  double increments_per_rad() const noexcept;

  // false when the result is not finite or does not fit an INTEGER32.
  bool position_to_drive(double position_rad, std::int32_t& out) const noexcept;
  bool velocity_to_drive(double velocity_rad_s, std::int32_t& out) const noexcept;
  double position_from_drive(std::int32_t increments) const noexcept;
  double velocity_from_drive(std::int32_t units) const noexcept;
  double current_from_drive(std::int16_t per_mille) const noexcept;  // 0x6078
  double torque_from_drive(std::int16_t per_mille) const noexcept;   // 0x6077
};

}  // namespace joule::drives
