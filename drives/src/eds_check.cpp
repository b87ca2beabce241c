// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/eds_check.hpp"

#include <cstdlib>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/drives/cia402.hpp"

namespace joule::drives {
namespace {

// What the EDS says the drive offers for each of jouled's features, and what jouled does
// without it (for `jouled --check`).
std::vector<std::string> features(const canopen::Eds& eds, const EdsNeeds& a, CurrentFeedback current) {
  auto has = [&](std::uint16_t index) { return eds.find(index, 0) != nullptr || eds.find(index, 1) != nullptr; };
  std::vector<std::string> f;
  auto line = [&](const std::string& feature, bool yes, const std::string& detail) {
    f.push_back(feature + ": " + (yes ? "yes" : "no") + (detail.empty() ? "" : " (" + detail + ")"));
  };
  const canopen::EdsObject* modes = eds.find(od::kSupportedDriveModes, 0);
  const std::string mode = "mode " + std::string(to_string(a.mode));
  if (modes == nullptr) {
    line(mode, false, "no 0x6502: checked on the drive at start-up");
  } else {
    char* end = nullptr;
    const unsigned long bits = std::strtoul(modes->default_value.c_str(), &end, 0);
    const bool known = end != modes->default_value.c_str() && *end == '\0';
    line(mode, !known || (bits & supported_mode_bit(to_mode(a.mode))) != 0,
         "0x6502 = " + (modes->default_value.empty() ? std::string("?") : modes->default_value) +
             (known ? "" : ", checked on the drive at start-up"));
  }
  switch (current) {
    case CurrentFeedback::kCurrent: line("measured energy", true, "current actual value 0x6078"); break;
    case CurrentFeedback::kTorque: line("measured energy", true, "from the torque 0x6077 over K"); break;
    case CurrentFeedback::kNone:
      line("measured energy", false, "neither 0x6078 nor 0x6077: moves run, measured_* null");
      break;
  }
  if (a.current_mean_index != 0) {
    line("period-mean current", eds.find(a.current_mean_index, a.current_mean_sub) != nullptr,
         canopen::object_address(a.current_mean_index, a.current_mean_sub));
  }
  line("rated current 0x6075", has(od::kMotorRatedCurrent),
       has(od::kMotorRatedCurrent)  ? ""
       : a.rated_current_configured ? "motor.rated_current used"
                                    : "set motor.rated_current");
  line("master supervision", has(canopen::od::kConsumerHeartbeatTime) && has(od::kAbortConnectionOptionCode),
       "0x1016 heartbeat consumer, 0x6007 abort connection");
  line("quick stop settings", has(od::kQuickStopOptionCode) && has(od::kQuickStopDeceleration), "0x605A, 0x6085");
  if (a.brake_output) line("brake output", has(od::kDigitalOutputs), "0x60FE");
  if (a.homing) {
    bool mode_ok = true;
    if (modes != nullptr) {
      char* end = nullptr;
      const unsigned long bits = std::strtoul(modes->default_value.c_str(), &end, 0);
      if (end != modes->default_value.c_str() && *end == '\0')
        mode_ok = (bits & supported_mode_bit(Mode::kHoming)) != 0;
    }
    line("homing", mode_ok && has(od::kHomingMethod) && has(od::kHomingSpeeds) && has(od::kHomingAcceleration),
         "mode 6 in 0x6502, 0x6098, 0x6099, 0x609A" +
             std::string(has(od::kHomeOffset) ? ", 0x607C" : "; no 0x607C: offset must be 0"));
  }
  line("identity", has(canopen::od::kIdentityObject), "0x1018");
  return f;
}

}  // namespace

EdsFit check_eds(const canopen::Eds& eds, const EdsNeeds& needs) {
  EdsFit fit;
  fit.current = eds.find(od::kCurrentActualValue, 0) != nullptr  ? CurrentFeedback::kCurrent
                : eds.find(od::kTorqueActualValue, 0) != nullptr ? CurrentFeedback::kTorque
                                                                 : CurrentFeedback::kNone;
  fit.features = features(eds, needs, fit.current);
  DriveSetupConfig dc;
  dc.node = needs.node;
  dc.mode = needs.mode;
  dc.current_mean_index = needs.current_mean_index;
  dc.current_mean_sub = needs.current_mean_sub;
  fit.problems = canopen::check_mapping(eds, cycle_rpdo(dc).mapping, canopen::PdoDirection::kReceive);
  for (const auto& pdo : {cycle_tpdo(dc, fit.current), cycle_velocity_tpdo(dc)}) {
    for (auto& p : canopen::check_mapping(eds, pdo.mapping, canopen::PdoDirection::kTransmit))
      fit.problems.push_back(std::move(p));
  }
  return fit;
}

}  // namespace joule::drives
