// SPDX-License-Identifier: Apache-2.0
#pragma once
// A drive's EDS against what jouled's cycle needs of it, before the bus is touched (`jouled
// --check`): what the drive offers for each feature, and every PDO mapping entry that does not fit.

#include <cstdint>
#include <string>
#include <vector>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/eds.hpp"
#include "joule/drives/setup.hpp"

namespace joule::drives {

struct EdsNeeds {
  canopen::NodeId node = 1;
  StreamMode mode = StreamMode::kCsp;
  std::uint16_t current_mean_index = 0;  // 0: no period-mean current object
  std::uint8_t current_mean_sub = 0;
  bool rated_current_configured = false;  // motor.rated_current stands in for a missing 0x6075
  bool brake_output = false;              // jouled switches the brake (0x60FE)
  bool homing = false;
};

struct EdsFit {
  CurrentFeedback current = CurrentFeedback::kNone;  // what the drive measures current with
  std::vector<std::string> features;                 // "feature: yes|no (detail)", one a line
  std::vector<std::string> problems;                 // mapping entries that do not fit; empty: it fits
};

EdsFit check_eds(const canopen::Eds& eds, const EdsNeeds& needs);

}  // namespace joule::drives
