// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/eds_check.hpp"

#include <algorithm>
#include <cstdlib>
#include <optional>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/drives/cia402.hpp"

namespace joule::drives {
namespace {

bool has_object(const canopen::Eds& eds, std::uint16_t index) {
  return eds.find(index, 0) != nullptr || eds.find(index, 1) != nullptr;
}

// 0x6502's default, where the EDS gives one as a number.
std::optional<std::uint32_t> supported_modes(const canopen::Eds& eds) {
  const canopen::EdsObject* modes = eds.find(od::kSupportedDriveModes, 0);
  if (modes == nullptr) return std::nullopt;
  char* end = nullptr;
  const unsigned long bits = std::strtoul(modes->default_value.c_str(), &end, 0);
  if (end == modes->default_value.c_str() || *end != '\0') return std::nullopt;
  return static_cast<std::uint32_t>(bits);
}

std::string mode_names(std::uint32_t bits) {
  std::string out;
  for (Mode m : {Mode::kProfilePosition, Mode::kVelocity, Mode::kProfileVelocity, Mode::kProfileTorque, Mode::kHoming,
                 Mode::kInterpolatedPosition, Mode::kCyclicSynchronousPosition, Mode::kCyclicSynchronousVelocity,
                 Mode::kCyclicSynchronousTorque}) {
    if ((bits & supported_mode_bit(m)) != 0) out += (out.empty() ? "" : ", ") + std::string(to_string(m));
  }
  return out.empty() ? "none" : out;
}

std::string names(const std::vector<canopen::MappedObject>& entries) {
  std::string out;
  for (const auto& e : entries) out += (out.empty() ? "" : ", ") + canopen::object_address(e.index, e.sub);
  return out.empty() ? "nothing" : out;
}

// What the EDS says the drive offers for each of jouled's features, and what jouled does
// without it (for `jouled --check`).
std::vector<std::string> features(const canopen::Eds& eds, const EdsNeeds& a, CurrentFeedback current) {
  auto has = [&](std::uint16_t index) { return has_object(eds, index); };
  std::vector<std::string> f;
  auto line = [&](const std::string& feature, bool yes, const std::string& detail) {
    f.push_back(feature + ": " + (yes ? "yes" : "no") + (detail.empty() ? "" : " (" + detail + ")"));
  };
  const canopen::EdsObject* modes = eds.find(od::kSupportedDriveModes, 0);
  const std::optional<std::uint32_t> bits = supported_modes(eds);
  const std::string mode = "mode " + std::string(to_string(a.mode));
  if (modes == nullptr) {
    line(mode, false, "no 0x6502: checked on the drive at start-up");
  } else {
    line(mode, !bits || (*bits & supported_mode_bit(to_mode(a.mode))) != 0,
         "0x6502 = " + (modes->default_value.empty() ? std::string("?") : modes->default_value) +
             (bits ? "" : ", checked on the drive at start-up"));
  }
  if (bits) {
    f.push_back("modes offered: " + mode_names(*bits) + " (0x6502)");
  } else {
    // Without a default in 0x6502, the objects each mode needs say what it can be.
    std::string from_objects;
    const std::pair<const char*, std::vector<std::uint16_t>> by_objects[] = {
        {"pp", {od::kTargetPosition, od::kProfileVelocity, od::kProfileAcceleration}},
        {"csp", {od::kTargetPosition, od::kInterpolationTimePeriod}},
        {"csv", {od::kTargetVelocity, od::kInterpolationTimePeriod}},
        {"hm", {od::kHomingMethod}}};
    for (const auto& [name, objects] : by_objects) {
      if (std::all_of(objects.begin(), objects.end(), has))
        from_objects += (from_objects.empty() ? "" : ", ") + std::string(name);
    }
    f.push_back("modes offered: " + (from_objects.empty() ? std::string("none") : from_objects) +
                " (no default in 0x6502: from the objects present)");
  }
  if (const canopen::EdsObject* n = eds.find(0x60E3, 0); n != nullptr) {
    std::string methods;
    for (unsigned sub = 1; sub < 256; ++sub) {
      const canopen::EdsObject* m = eds.find(0x60E3, static_cast<std::uint8_t>(sub));
      if (m == nullptr) continue;
      try {
        methods +=
            (methods.empty() ? "" : ", ") + std::to_string(canopen::evaluate_eds_value(m->default_value, a.node));
      } catch (const canopen::EdsError&) {
        methods += (methods.empty() ? "" : ", ") + std::string("?");
      }
    }
    f.push_back("homing methods: " + (methods.empty() ? std::string("none listed") : methods) + " (0x60E3)");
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
  {
    const canopen::EdsObject* option = eds.find(od::kQuickStopOptionCode, 0);
    std::string detail = "0x605A";
    if (option != nullptr) {
      detail += std::string(" ") + (option->writable() ? "writable" : to_string(option->access));
      if (!option->default_value.empty()) detail += ", default " + option->default_value;
      if (!option->writable()) detail += ": quick_stop.option_code cannot be set";
    } else {
      detail += " missing";
    }
    detail += has(od::kQuickStopDeceleration) ? "; 0x6085" : "; no 0x6085";
    line("quick stop settings", option != nullptr && has(od::kQuickStopDeceleration), detail);
  }
  std::string fixed, free;
  for (const EdsPdo& p : eds_pdos(eds, a.node)) {
    const std::string name =
        std::string(p.direction == canopen::PdoDirection::kReceive ? "RPDO" : "TPDO") + std::to_string(p.number);
    if (p.fixed)
      fixed += (fixed.empty() ? "" : "; ") + name + " = " + names(p.entries);
    else
      free += (free.empty() ? "" : ", ") + name;
  }
  f.push_back("PDO mappings: " + (fixed.empty() ? std::string() : "fixed " + fixed) +
              (fixed.empty() || free.empty() ? "" : "; ") + (free.empty() ? std::string() : "free " + free) +
              (fixed.empty() && free.empty() ? "none described" : ""));
  if (a.brake_output) line("brake output", has(od::kDigitalOutputs), "0x60FE");
  if (a.homing) {
    const bool mode_ok = !bits || (*bits & supported_mode_bit(Mode::kHoming)) != 0;
    line("homing", mode_ok && has(od::kHomingMethod) && has(od::kHomingSpeeds) && has(od::kHomingAcceleration),
         "mode 6 in 0x6502, 0x6098, 0x6099, 0x609A" +
             std::string(has(od::kHomeOffset) ? ", 0x607C" : "; no 0x607C: offset must be 0"));
  }
  line("identity", has(canopen::od::kIdentityObject), "0x1018");
  return f;
}

}  // namespace

std::vector<EdsPdo> eds_pdos(const canopen::Eds& eds, canopen::NodeId node) {
  std::vector<EdsPdo> out;
  for (const auto direction : {canopen::PdoDirection::kReceive, canopen::PdoDirection::kTransmit}) {
    const std::uint16_t base =
        direction == canopen::PdoDirection::kReceive ? canopen::od::kRpdoMappingBase : canopen::od::kTpdoMappingBase;
    for (unsigned n = 1; n <= 512; ++n) {
      const auto index = static_cast<std::uint16_t>(base + n - 1);
      const canopen::EdsObject* count = eds.find(index, 0);
      if (count == nullptr) continue;
      EdsPdo p;
      p.direction = direction;
      p.number = n;
      p.fixed = !count->writable();
      std::int64_t entries = 0;
      try {
        entries = canopen::evaluate_eds_value(count->default_value.empty() ? "0" : count->default_value, node);
      } catch (const canopen::EdsError&) {}
      for (unsigned sub = 1; sub <= 64; ++sub) {
        const canopen::EdsObject* e = eds.find(index, static_cast<std::uint8_t>(sub));
        if (e == nullptr) continue;
        if (!e->writable()) p.fixed = true;
        if (static_cast<std::int64_t>(sub) > entries) continue;
        try {
          const auto v = static_cast<std::uint32_t>(canopen::evaluate_eds_value(e->default_value, node));
          if (v != 0) p.entries.push_back(canopen::parse_mapping_entry(v));
        } catch (const canopen::EdsError&) {}
      }
      out.push_back(std::move(p));
    }
  }
  return out;
}

std::vector<std::string> mode_problems(const canopen::Eds& eds, const EdsNeeds& needs, StreamMode mode) {
  std::vector<std::string> problems;
  const std::string why = " (mode " + std::string(to_string(mode)) + ")";
  if (const std::optional<std::uint32_t> bits = supported_modes(eds);
      bits && (*bits & supported_mode_bit(to_mode(mode))) == 0) {
    problems.push_back("0x6502 = " + canopen::hex32(*bits) + " (" + mode_names(*bits) + ") does not offer " +
                       std::string(to_string(to_mode(mode))));
  }
  // The objects setup and the moves write by SDO.
  std::vector<std::pair<std::uint16_t, std::uint8_t>> written{{od::kModesOfOperation, 0}};
  if (mode != StreamMode::kPp) {
    written.emplace_back(od::kInterpolationTimePeriod, 1);
    written.emplace_back(od::kInterpolationTimePeriod, 2);
  } else {
    for (std::uint16_t i : {od::kProfileVelocity, od::kProfileAcceleration, od::kProfileDeceleration})
      written.emplace_back(i, 0);
  }
  for (const auto& [index, sub] : written) {
    const canopen::EdsObject* o = eds.find(index, sub);
    const std::string name = canopen::object_address(index, sub);
    if (o == nullptr)
      problems.push_back(name + " does not exist in the EDS: jouled writes it" + why);
    else if (!o->writable())
      problems.push_back(name + " (" + o->name + ") is " + canopen::to_string(o->access) + ": jouled writes it" + why);
  }
  // The cycle's own PDOs, where jouled maps them.
  DriveSetupConfig dc;
  dc.node = needs.node;
  dc.mode = mode;
  dc.current_mean_index = needs.current_mean_index;
  dc.current_mean_sub = needs.current_mean_sub;
  const CurrentFeedback current = eds.find(od::kCurrentActualValue, 0) != nullptr  ? CurrentFeedback::kCurrent
                                  : eds.find(od::kTorqueActualValue, 0) != nullptr ? CurrentFeedback::kTorque
                                                                                   : CurrentFeedback::kNone;
  const canopen::PdoConfig pdos[] = {cycle_rpdo(dc), cycle_tpdo(dc, current), cycle_velocity_tpdo(dc)};
  const std::vector<EdsPdo> described = eds_pdos(eds, needs.node);
  for (const canopen::PdoConfig& pdo : pdos) {
    for (auto& p : canopen::check_mapping(eds, pdo.mapping, pdo.direction)) problems.push_back(p + why);
    const auto it = std::find_if(described.begin(), described.end(), [&](const EdsPdo& d) {
      return d.direction == pdo.direction && d.number == pdo.number;
    });
    const std::string name =
        std::string(pdo.direction == canopen::PdoDirection::kReceive ? "RPDO" : "TPDO") + std::to_string(pdo.number);
    if (it != described.end() && it->fixed &&
        it->entries != std::vector<canopen::MappedObject>(pdo.mapping.entries().begin(), pdo.mapping.entries().end())) {
      problems.push_back(name + "'s mapping is fixed (" + names(it->entries) + "): jouled maps " +
                         names({pdo.mapping.entries().begin(), pdo.mapping.entries().end()}) + " there" + why);
    }
  }
  return problems;
}

EdsFit check_eds(const canopen::Eds& eds, const EdsNeeds& needs) {
  EdsFit fit;
  fit.current = eds.find(od::kCurrentActualValue, 0) != nullptr  ? CurrentFeedback::kCurrent
                : eds.find(od::kTorqueActualValue, 0) != nullptr ? CurrentFeedback::kTorque
                                                                 : CurrentFeedback::kNone;
  fit.features = features(eds, needs, fit.current);
  fit.problems = mode_problems(eds, needs, needs.mode);
  for (StreamMode m : {StreamMode::kCsp, StreamMode::kCsv, StreamMode::kPp}) {
    if (mode_problems(eds, needs, m).empty()) fit.working_modes.push_back(m);
  }
  std::string works;
  for (StreamMode m : fit.working_modes) works += (works.empty() ? "" : ", ") + std::string(to_string(m));
  fit.features.push_back("modes jouled can run with it: " + (works.empty() ? std::string("none") : works));
  return fit;
}

}  // namespace joule::drives
