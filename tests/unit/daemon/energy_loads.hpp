// SPDX-License-Identifier: Apache-2.0
#pragma once
// The loads the energy tests run joule-vdrive's motor under: none, viscous + Coulomb friction, a
// constant (gravity-like) load; and the drive's current limit as joule-vdrive's config sets it.

#include "joule/vdrive/virtual_drive.hpp"

namespace joule::daemon::testing {

enum class Load { kNone, kFriction, kGravity };

inline const char* name(Load l) {
  return l == Load::kNone ? "frictionless" : l == Load::kFriction ? "friction" : "gravity";
}

inline void apply(Load load, vdrive::VirtualDriveConfig& vc) {
  vc.motor.current_limit_a = 3.0 * vc.rated_current_a;
  if (load == Load::kFriction) {
    vc.motor.viscous_nm_s_rad = 2e-4;
    vc.motor.coulomb_nm = 0.01;
  } else if (load == Load::kGravity) {
    vc.motor.load_nm = 0.05;
  }
}

}  // namespace joule::daemon::testing
