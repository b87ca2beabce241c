// SPDX-License-Identifier: Apache-2.0
#pragma once
// joule-vdrive's YAML file: one entry per drive with its motor, for emulating a machine whose
// axes differ. Unknown keys are errors; every error names file:line:column and the key.
//
//   drives:
//     - node: 2
//       name: lift
//       motor: {inertia: 1.2e-4, resistance: 0.9, torque_constant: 0.11, viscous: 2e-5,
//               coulomb: 0.005, load: 0.02, current_limit: 9}
//       encoder: 4096            # increments per motor revolution
//       rated_current: 3.0       # A (0x6075)
//       rated_torque: 0.33       # N m (0x6076)
//       heartbeat_ms: 100        # initial 0x1017
//       switches: {negative_limit: -3, positive_limit: 9, home: 1.2, index_phase: 0.3}
//                                # motor rad from where it powers on (homing mode 6)

#include <string>
#include <vector>

#include "joule/config/error.hpp"
#include "joule/vdrive/virtual_drive.hpp"

namespace joule::vdrive {

struct DriveEntry {
  VirtualDriveConfig config;
  unsigned heartbeat_ms = 0;
};

// The same strict reader and error as jouled's configuration (joule::config::StrictYaml).
using ConfigError = config::ConfigError;

std::vector<DriveEntry> load_config(const std::string& path);
std::vector<DriveEntry> parse_config(const std::string& text, const std::string& source = "config");

}  // namespace joule::vdrive
