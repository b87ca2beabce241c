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
  // mode pp with S-curves (profile s-curve or quadratic-spline, or limits.jerk): each move writes
  // 0x6086 = 3 (jerk-limited ramp) and the profile jerk 0x60A4.
  bool profile_jerk = false;
};

// A PDO mapping the EDS describes (0x1600+ / 0x1A00+): its entries' defaults, and whether it is
// fixed (sub 0 or an entry `const`, or not writable): jouled cannot remap it.
struct EdsPdo {
  canopen::PdoDirection direction = canopen::PdoDirection::kReceive;
  unsigned number = 1;
  std::vector<canopen::MappedObject> entries;
  bool fixed = false;
};
std::vector<EdsPdo> eds_pdos(const canopen::Eds& eds, canopen::NodeId node);

struct EdsFit {
  CurrentFeedback current = CurrentFeedback::kNone;  // what the drive measures current with
  std::vector<std::string> features;                 // "feature: yes|no (detail)", one a line
  // Every object the configured mode needs that the drive lacks or cannot take (mapping entries,
  // the objects setup writes, a fixed mapping that must be remapped); empty: it fits.
  std::vector<std::string> problems;
  std::vector<StreamMode> working_modes;  // the modes jouled runs that this drive fits
  PdoLayout layout{};                     // for the configured mode: jouled's own, or the drive's fixed PDOs
  std::uint8_t profile_jerk_subs = 0;     // see eds_profile_jerk_subs
};

// How many profile jerks (0x60A4:01..n) a move writes, one jerk to each: those present and
// writable from sub 1 on, where 0x6086 (motion profile type) is writable; 0: the drive's generator
// runs trapezoids only.
std::uint8_t eds_profile_jerk_subs(const canopen::Eds& eds);

EdsFit check_eds(const canopen::Eds& eds, const EdsNeeds& needs);
// What `mode` needs of the drive that the EDS does not offer: every object, one a line. `layout`
// (when given) gets the PDOs it would use: jouled's own mappings, or, where the drive's are fixed,
// those of its fixed PDOs that carry exactly the cycle's objects.
std::vector<std::string> mode_problems(const canopen::Eds& eds, const EdsNeeds& needs, StreamMode mode,
                                       PdoLayout* layout = nullptr);

}  // namespace joule::drives
