// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/units.hpp"

#include <cmath>
#include <limits>
#include <numbers>

namespace joule::drives {
namespace {

bool to_int32(double v, std::int32_t& out) noexcept {
  const double r = std::nearbyint(v);
  if (!std::isfinite(r) || r < std::numeric_limits<std::int32_t>::min() ||
      r > std::numeric_limits<std::int32_t>::max()) {
    return false;
  }
  out = static_cast<std::int32_t>(r);
  return true;
}

bool positive(double v) { return std::isfinite(v) && v > 0.0; }

}  // namespace

std::string DriveUnits::validate() const {
  if (!positive(increments_per_revolution)) return "increments_per_revolution must be > 0";
  if (!positive(gear_ratio)) return "gear_ratio must be > 0";
  if (!positive(velocity_factor)) return "velocity_factor must be > 0";
  if (!positive(rated_current_a)) return "rated_current (0x6075) must be > 0";
  if (!positive(rated_torque_nm)) return "rated_torque (0x6076) must be > 0";
  return {};
}

double DriveUnits::increments_per_rad() const noexcept {
  return increments_per_revolution * gear_ratio / (2.0 * std::numbers::pi);
}

bool DriveUnits::position_to_drive(double position_rad, std::int32_t& out) const noexcept {
  return to_int32(position_rad * increments_per_rad(), out);
}

bool DriveUnits::velocity_to_drive(double velocity_rad_s, std::int32_t& out) const noexcept {
  return to_int32(velocity_rad_s * increments_per_rad() * velocity_factor, out);
}

double DriveUnits::position_from_drive(std::int32_t increments) const noexcept {
  return increments / increments_per_rad();
}

double DriveUnits::velocity_from_drive(std::int32_t units) const noexcept {
  return units / (increments_per_rad() * velocity_factor);
}

double DriveUnits::current_from_drive(std::int16_t per_mille) const noexcept {
  return per_mille / 1000.0 * rated_current_a;
}

double DriveUnits::torque_from_drive(std::int16_t per_mille) const noexcept {
  return per_mille / 1000.0 * rated_torque_nm;
}

}  // namespace joule::drives
