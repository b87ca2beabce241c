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
    f.push_back("modes offered: " + mode_list(*bits) + " (0x6502)");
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
  if (a.mode == StreamMode::kPp || (bits && (*bits & supported_mode_bit(Mode::kProfilePosition)) != 0)) {
    const std::uint8_t n = eds_profile_jerk_subs(eds);
    line("S-curves in pp", n > 0,
         n > 0
             ? "0x6086 jerk-limited ramp, profile jerk 0x60A4:01" + std::string(n > 1 ? "..0" + std::to_string(n) : "")
             : "no writable 0x6086 and 0x60A4:01: the drive's generator runs trapezoids");
  }
  line("identity", has(canopen::od::kIdentityObject), "0x1018");
  return f;
}

}  // namespace

std::uint8_t eds_profile_jerk_subs(const canopen::Eds& eds) {
  const canopen::EdsObject* type = eds.find(od::kMotionProfileType, 0);
  if (type == nullptr || !type->writable()) return 0;
  std::uint8_t n = 0;
  for (std::uint8_t sub = 1; sub <= 6; ++sub) {
    const canopen::EdsObject* j = eds.find(od::kProfileJerk, sub);
    if (j == nullptr || !j->writable()) break;
    n = sub;
  }
  return n;
}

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

namespace {

// The drive's fixed PDOs that carry exactly what the cycle needs in `mode`: controlword and
// target; statusword and position (then current or torque, or nothing); the velocity (optional).
std::optional<PdoLayout> fixed_layout(const std::vector<EdsPdo>& pdos, StreamMode mode) {
  using canopen::MappedObject;
  using canopen::PdoDirection;
  const std::uint16_t target = targets_position(mode) ? od::kTargetPosition : od::kTargetVelocity;
  const std::vector<MappedObject> rx{{od::kControlword, 0, 16}, {target, 0, 32}};
  const std::vector<MappedObject> controlword{{od::kControlword, 0, 16}};
  unsigned controlword_only = 0;
  const std::vector<MappedObject> status{{od::kStatusword, 0, 16}, {od::kPositionActualValue, 0, 32}};
  const std::vector<MappedObject> velocity{{od::kVelocityActualValue, 0, 32}};
  PdoLayout l;
  l.fixed = true;
  l.rpdo = l.tpdo = 0;
  l.velocity_tpdo = 0;
  for (const EdsPdo& p : pdos) {
    if (!p.fixed) continue;
    if (p.direction == PdoDirection::kReceive) {
      if (l.rpdo == 0 && p.entries == rx) l.rpdo = p.number;
      if (controlword_only == 0 && p.entries == controlword) controlword_only = p.number;
      continue;
    }
    if (p.entries == velocity && l.velocity_tpdo == 0) l.velocity_tpdo = p.number;
    if (l.tpdo != 0 || p.entries.size() < 2 || !std::equal(status.begin(), status.end(), p.entries.begin())) continue;
    if (p.entries.size() == 2) {
      l.tpdo = p.number;
      l.current = CurrentFeedback::kNone;
    } else if (p.entries.size() == 3 && p.entries[2].bits == 16 &&
               (p.entries[2].index == od::kCurrentActualValue || p.entries[2].index == od::kTorqueActualValue)) {
      l.tpdo = p.number;
      l.current = p.entries[2].index == od::kCurrentActualValue ? CurrentFeedback::kCurrent : CurrentFeedback::kTorque;
    }
  }
  // PP can take its target by SDO before each move: the controlword alone will do.
  if (l.rpdo == 0 && mode == StreamMode::kPp && controlword_only != 0) {
    l.rpdo = controlword_only;
    l.rpdo_target = false;
  }
  if (l.rpdo == 0 || l.tpdo == 0) return std::nullopt;
  return l;
}

// A fixed PDO must already be synchronous (transmission type 1..240) where jouled cannot set it.
void check_fixed_transmission(const canopen::Eds& eds, canopen::NodeId node, canopen::PdoDirection direction,
                              unsigned number, const std::string& why, std::vector<std::string>& problems) {
  const bool rx = direction == canopen::PdoDirection::kReceive;
  const auto index = static_cast<std::uint16_t>(
      (rx ? canopen::od::kRpdoCommunicationBase : canopen::od::kTpdoCommunicationBase) + number - 1);
  const std::string name = std::string(rx ? "RPDO" : "TPDO") + std::to_string(number);
  const canopen::EdsObject* type = eds.find(index, 2);
  if (type == nullptr) {
    problems.push_back(name + ": " + canopen::object_address(index, 2) + " (transmission type) does not exist" + why);
    return;
  }
  if (type->writable()) return;  // setup makes it synchronous
  std::int64_t t = -1;
  try {
    t = canopen::evaluate_eds_value(type->default_value, node);
  } catch (const canopen::EdsError&) {}
  if (t < 1 || t > 240) {
    problems.push_back(name + ": transmission type " + canopen::object_address(index, 2) + " is fixed at " +
                       (type->default_value.empty() ? "?" : type->default_value) + ", not synchronous (1..240)" + why);
  }
}

}  // namespace

std::vector<std::string> mode_problems(const canopen::Eds& eds, const EdsNeeds& needs, StreamMode mode,
                                       PdoLayout* layout_out) {
  std::vector<std::string> problems;
  const std::string why = " (mode " + std::string(to_string(mode)) + ")";
  if (const std::optional<std::uint32_t> bits = supported_modes(eds);
      bits && (*bits & supported_mode_bit(to_mode(mode))) == 0) {
    problems.push_back("0x6502 = " + canopen::hex32(*bits) + " (" + mode_list(*bits) + ") does not offer " +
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
  if (mode == StreamMode::kPp && needs.profile_jerk && eds_profile_jerk_subs(eds) == 0) {
    problems.push_back(
        "0x6086:00 and 0x60A4:01 must exist and be writable for S-curves: the axis's profile (s-curve or "
        "quadratic-spline) or limits.jerk runs on the drive's jerk-limited ramp" +
        why + "; use profile: trapezoid without limits.jerk");
  }
  // The cycle's own PDOs where jouled maps them; the drive's where they are fixed and carry them.
  DriveSetupConfig dc;
  dc.node = needs.node;
  dc.mode = mode;
  dc.current_mean_index = needs.current_mean_index;
  dc.current_mean_sub = needs.current_mean_sub;
  const CurrentFeedback current = eds.find(od::kCurrentActualValue, 0) != nullptr  ? CurrentFeedback::kCurrent
                                  : eds.find(od::kTorqueActualValue, 0) != nullptr ? CurrentFeedback::kTorque
                                                                                   : CurrentFeedback::kNone;
  const std::vector<EdsPdo> described = eds_pdos(eds, needs.node);
  std::vector<std::string> own;
  // A drive without 0x606C: the velocity from the position (unless the mean current needs TPDO 2).
  const bool velocity_tpdo = eds.find(od::kVelocityActualValue, 0) != nullptr || needs.current_mean_index != 0;
  std::vector<canopen::PdoConfig> pdos{cycle_rpdo(dc), cycle_tpdo(dc, current)};
  if (velocity_tpdo) pdos.push_back(cycle_velocity_tpdo(dc));
  for (const canopen::PdoConfig& pdo : pdos) {
    for (auto& p : canopen::check_mapping(eds, pdo.mapping, pdo.direction)) own.push_back(p + why);
    const auto it = std::find_if(described.begin(), described.end(), [&](const EdsPdo& d) {
      return d.direction == pdo.direction && d.number == pdo.number;
    });
    const std::string name =
        std::string(pdo.direction == canopen::PdoDirection::kReceive ? "RPDO" : "TPDO") + std::to_string(pdo.number);
    const std::vector<canopen::MappedObject> mapped(pdo.mapping.entries().begin(), pdo.mapping.entries().end());
    if (it != described.end() && it->fixed && it->entries != mapped) {
      own.push_back(name + "'s mapping is fixed (" + names(it->entries) + "): jouled maps " + names(mapped) + " there" +
                    why);
    }
  }
  PdoLayout layout{};
  if (!velocity_tpdo) layout.velocity_tpdo = 0;
  const bool any_fixed = std::any_of(described.begin(), described.end(), [](const EdsPdo& p) { return p.fixed; });
  const std::optional<PdoLayout> fixed = any_fixed ? fixed_layout(described, mode) : std::nullopt;
  if (!own.empty() && fixed) {
    // The drive's own PDOs carry what the cycle needs: used as they are.
    layout = *fixed;
    if (needs.current_mean_index != 0) {
      problems.push_back("feedback.current_mean " +
                         canopen::object_address(needs.current_mean_index, needs.current_mean_sub) +
                         ": the drive's fixed TPDOs do not carry it" + why);
    }
    for (const EdsPdo& p : described) {
      const bool used = (p.direction == canopen::PdoDirection::kReceive && p.number == layout.rpdo) ||
                        (p.direction == canopen::PdoDirection::kTransmit &&
                         (p.number == layout.tpdo || p.number == layout.velocity_tpdo));
      if (!used) continue;
      canopen::PdoMapping m;
      for (const auto& e : p.entries) m.objects[m.count++] = e;
      for (auto& problem : canopen::check_mapping(eds, m, p.direction)) problems.push_back(problem + why);
      check_fixed_transmission(eds, needs.node, p.direction, p.number, why, problems);
    }
    if (!layout.rpdo_target) {  // the target by SDO
      const canopen::EdsObject* t = eds.find(od::kTargetPosition, 0);
      if (t == nullptr || !t->writable())
        problems.push_back("0x607A:00 must be writable by SDO: no fixed RPDO carries the target" + why);
    }
  } else {
    problems.insert(problems.end(), own.begin(), own.end());
    if (any_fixed && !own.empty()) {
      problems.push_back(std::string("none of the drive's fixed PDOs carries exactly controlword + ") +
                         (targets_position(mode) ? "target position" : "target velocity") +
                         " and statusword + position actual value (+ current or torque)" + why);
    }
  }
  if (layout_out) *layout_out = layout;
  return problems;
}

EdsFit check_eds(const canopen::Eds& eds, const EdsNeeds& needs) {
  EdsFit fit;
  fit.current = eds.find(od::kCurrentActualValue, 0) != nullptr  ? CurrentFeedback::kCurrent
                : eds.find(od::kTorqueActualValue, 0) != nullptr ? CurrentFeedback::kTorque
                                                                 : CurrentFeedback::kNone;
  fit.problems = mode_problems(eds, needs, needs.mode, &fit.layout);
  fit.profile_jerk_subs = eds_profile_jerk_subs(eds);
  if (fit.layout.fixed) fit.current = fit.layout.current;  // what the drive's own TPDO carries
  fit.features = features(eds, needs, fit.current);
  if (!fit.layout.fixed && fit.layout.velocity_tpdo == 0 && fit.problems.empty())
    fit.features.push_back("velocity: no 0x606C: the velocity from the position");
  if (fit.layout.fixed && fit.problems.empty()) {
    fit.features.push_back("PDOs jouled uses: the drive's fixed RPDO" + std::to_string(fit.layout.rpdo) +
                           (fit.layout.rpdo_target ? "" : " (the target by SDO)") + " and TPDO" +
                           std::to_string(fit.layout.tpdo) +
                           (fit.layout.velocity_tpdo != 0 ? " and TPDO" + std::to_string(fit.layout.velocity_tpdo)
                                                          : std::string(", the velocity from the position")));
  }
  for (StreamMode m : {StreamMode::kCsp, StreamMode::kCsv, StreamMode::kPp}) {
    if (mode_problems(eds, needs, m).empty()) fit.working_modes.push_back(m);
  }
  std::string works;
  for (StreamMode m : fit.working_modes) works += (works.empty() ? "" : ", ") + std::string(to_string(m));
  fit.features.push_back("modes jouled can run with it: " + (works.empty() ? std::string("none") : works));
  return fit;
}

}  // namespace joule::drives
