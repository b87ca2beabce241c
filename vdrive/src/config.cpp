// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/config.hpp"

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <set>

#include "joule/config/strict_yaml.hpp"

namespace joule::vdrive {

std::vector<DriveEntry> parse_config(const std::string& text, const std::string& source) {
  const config::StrictYaml r(source);
  const YAML::Node root = r.parse(text);
  r.keys(root, "the file", {"drives", "dc_links"});
  // dc_links: the supplies drives share (dc_link.hpp), each drive naming its own with dc_link.
  std::map<std::string, std::shared_ptr<DcLink>> links;
  if (const YAML::Node l = root["dc_links"]) {
    if (!l.IsSequence()) r.fail(l, "dc_links: a list of {name, brake_resistor, regen_efficiency, motoring_efficiency}");
    for (const YAML::Node& n : l) {
      r.keys(n, "a dc link", {"name", "brake_resistor", "regen_efficiency", "motoring_efficiency"});
      if (!n["name"]) r.fail(n, "a dc link needs 'name'");
      const std::string name = r.text(n["name"], "name");
      if (links.count(name) != 0) r.fail(n["name"], "dc link '" + name + "' is defined twice");
      auto link = DcLink::named(name);
      if (n["brake_resistor"]) link->set_brake_resistor(r.boolean(n["brake_resistor"], "brake_resistor"));
      if (n["regen_efficiency"]) link->set_regen_efficiency(r.number(n["regen_efficiency"], "regen_efficiency", 0, 1));
      if (n["motoring_efficiency"]) {
        const double m = r.number(n["motoring_efficiency"], "motoring_efficiency", 0, 1);
        if (!(m > 0.0)) r.fail(n["motoring_efficiency"], "motoring_efficiency must be above 0");
        link->set_motoring_efficiency(m);
      }
      links[name] = link;
    }
  }
  const YAML::Node list = root["drives"];
  if (!list.IsSequence() || list.size() == 0) r.fail(list, "drives must be a non-empty list");
  std::vector<DriveEntry> out;
  std::set<unsigned> nodes;
  for (const YAML::Node& d : list) {
    r.keys(d, "a drive",
           {"node", "name", "motor", "encoder", "rated_current", "rated_torque", "heartbeat_ms", "brake", "hide",
            "statusword_after_controlword", "switches", "eds", "dc_link"});
    DriveEntry e;
    if (!d["node"]) r.fail(d, "a drive needs 'node' (1..127)");
    const double node = r.at_least(d["node"], "node", 1);
    if (node > 127 || node != std::floor(node)) r.fail(d["node"], "node must be an integer 1..127");
    e.config.node = static_cast<canopen::NodeId>(node);
    if (!nodes.insert(e.config.node).second)
      r.fail(d["node"], "node " + std::to_string(e.config.node) + " is defined twice");
    e.config.serial = e.config.node;
    if (d["name"]) e.config.name = r.text(d["name"], "name");
    if (d["encoder"]) e.config.increments_per_revolution = r.above(d["encoder"], "encoder", 0);
    if (d["rated_current"]) e.config.rated_current_a = r.above(d["rated_current"], "rated_current", 0);
    if (d["rated_torque"]) e.config.rated_torque_nm = r.above(d["rated_torque"], "rated_torque", 0);
    if (d["heartbeat_ms"])
      e.heartbeat_ms = static_cast<unsigned>(r.integer(d["heartbeat_ms"], "heartbeat_ms", 0, 65535));
    e.config.motor.current_limit_a = 3.0 * e.config.rated_current_a;
    if (const YAML::Node m = d["motor"]) {
      r.keys(m, "motor", {"inertia", "resistance", "torque_constant", "viscous", "coulomb", "load", "current_limit"});
      auto& p = e.config.motor;
      if (m["inertia"]) p.inertia_kg_m2 = r.above(m["inertia"], "inertia", 0);
      if (m["resistance"]) p.resistance_ohm = r.at_least(m["resistance"], "resistance", 0);
      if (m["torque_constant"]) p.torque_constant_nm_a = r.above(m["torque_constant"], "torque_constant", 0);
      if (m["viscous"]) p.viscous_nm_s_rad = r.at_least(m["viscous"], "viscous", 0);
      if (m["coulomb"]) p.coulomb_nm = r.at_least(m["coulomb"], "coulomb", 0);
      if (m["load"]) p.load_nm = r.number(m["load"], "load", -1e6, 1e6);
      if (m["current_limit"]) p.current_limit_a = r.above(m["current_limit"], "current_limit", 0);
    }
    if (const YAML::Node h = d["hide"]) {
      if (!h.IsSequence()) r.fail(h, "hide: a list of object indices, e.g. [0x6075, 0x6077, 0x6078]");
      for (const YAML::Node& x : h) {
        const std::string value = r.text(x, "hide[]");
        char* end = nullptr;
        const unsigned long index = std::strtoul(value.c_str(), &end, 0);
        if (value.empty() || *end != '\0' || index < 0x2000 || index > 0xFFFF)
          r.fail(x, "hide: " + value + ": expected an object index 0x2000..0xFFFF (an application object)");
        e.config.hidden_objects.push_back(static_cast<std::uint16_t>(index));
      }
    }
    if (d["eds"]) e.config.eds = r.text(d["eds"], "eds");  // the drive its EDS describes
    if (d["statusword_after_controlword"])
      e.config.statusword_after_controlword =
          r.boolean(d["statusword_after_controlword"], "statusword_after_controlword");
    if (const YAML::Node b = d["brake"]) {
      r.keys(b, "brake", {"torque", "engage_ms", "release_ms", "power_off_delay_ms"});
      auto& k = e.config.brake;
      if (!b["torque"]) r.fail(b, "brake: torque (N m, its holding torque) is required");
      k.torque_nm = r.above(b["torque"], "brake.torque", 0);
      auto ms = [&](const char* key, std::chrono::milliseconds& v) {
        if (b[key]) v = std::chrono::milliseconds{r.integer(b[key], std::string("brake.") + key, 0, 10000)};
      };
      ms("engage_ms", k.engage);
      ms("release_ms", k.release);
      ms("power_off_delay_ms", k.power_off_delay);
    }
    if (const YAML::Node sw = d["switches"]) {
      r.keys(sw, "switches", {"negative_limit", "positive_limit", "home", "index_phase"});
      auto& k = e.config.switches;
      if (sw["negative_limit"])
        k.negative_limit_rad = r.number(sw["negative_limit"], "switches.negative_limit", -1e6, 1e6);
      if (sw["positive_limit"])
        k.positive_limit_rad = r.number(sw["positive_limit"], "switches.positive_limit", -1e6, 1e6);
      if (sw["home"]) k.home_switch_rad = r.number(sw["home"], "switches.home", -1e6, 1e6);
      if (sw["index_phase"]) k.index_phase_rad = r.number(sw["index_phase"], "switches.index_phase", -1e6, 1e6);
      if (k.negative_limit_rad && k.positive_limit_rad && !(*k.negative_limit_rad < *k.positive_limit_rad))
        r.fail(sw, "switches: negative_limit must lie below positive_limit");
    }
    if (d["dc_link"]) {
      const std::string name = r.text(d["dc_link"], "dc_link");
      auto& link = links[name];
      if (!link) link = DcLink::named(name);  // not in dc_links: its defaults (ideal, no resistor)
      e.config.dc_link = link;
    }
    out.push_back(e);
  }
  return out;
}

std::vector<DriveEntry> load_config(const std::string& path) {
  return parse_config(config::StrictYaml::read_file(path), path);
}

}  // namespace joule::vdrive
