#include "joule/vdrive/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace joule::vdrive {
namespace {

std::string where(const std::string& source, const YAML::Node& n) {
  const YAML::Mark m = n.Mark();
  return source + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
}

void only_keys(const std::string& source, const YAML::Node& map, const std::set<std::string>& allowed, const std::string& what) {
  if (!map.IsMap()) throw ConfigError(where(source, map) + ": " + what + " must be a mapping");
  for (const auto& kv : map) {
    const std::string key = kv.first.as<std::string>();
    if (allowed.count(key) == 0) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw ConfigError(where(source, kv.first) + ": unknown key '" + key + "' in " + what + " (expected one of " + list + ")");
    }
  }
}

double number(const std::string& source, const YAML::Node& n, const std::string& key, double min, bool min_inclusive) {
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(where(source, n) + ": " + key + " must be a number");
  }
  if (!std::isfinite(v) || (min_inclusive ? v < min : v <= min)) {
    throw ConfigError(where(source, n) + ": " + key + " = " + n.as<std::string>() + " must be " + (min_inclusive ? ">= " : "> ") +
                      std::to_string(min));
  }
  return v;
}

}  // namespace

std::vector<DriveEntry> parse_config(const std::string& text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(source + ":" + std::to_string(e.mark.line + 1) + ":" + std::to_string(e.mark.column + 1) + ": " + e.msg);
  }
  only_keys(source, root, {"drives"}, "the file");
  const YAML::Node list = root["drives"];
  if (!list.IsSequence() || list.size() == 0) throw ConfigError(where(source, list) + ": drives must be a non-empty list");
  std::vector<DriveEntry> out;
  std::set<unsigned> nodes;
  for (const YAML::Node& d : list) {
    only_keys(source, d, {"node", "name", "motor", "encoder", "rated_current", "rated_torque", "heartbeat_ms"}, "a drive");
    DriveEntry e;
    if (!d["node"]) throw ConfigError(where(source, d) + ": a drive needs 'node' (1..127)");
    const double node = number(source, d["node"], "node", 1, true);
    if (node > 127 || node != std::floor(node)) throw ConfigError(where(source, d["node"]) + ": node must be an integer 1..127");
    e.config.node = static_cast<canopen::NodeId>(node);
    if (!nodes.insert(e.config.node).second) throw ConfigError(where(source, d["node"]) + ": node " + std::to_string(e.config.node) + " is defined twice");
    e.config.serial = e.config.node;
    if (d["name"]) e.config.name = d["name"].as<std::string>();
    if (d["encoder"]) e.config.increments_per_revolution = number(source, d["encoder"], "encoder", 0, false);
    if (d["rated_current"]) e.config.rated_current_a = number(source, d["rated_current"], "rated_current", 0, false);
    if (d["rated_torque"]) e.config.rated_torque_nm = number(source, d["rated_torque"], "rated_torque", 0, false);
    if (d["heartbeat_ms"]) e.heartbeat_ms = static_cast<unsigned>(number(source, d["heartbeat_ms"], "heartbeat_ms", 0, true));
    e.config.motor.current_limit_a = 3.0 * e.config.rated_current_a;
    if (const YAML::Node m = d["motor"]) {
      only_keys(source, m, {"inertia", "resistance", "torque_constant", "viscous", "coulomb", "load", "current_limit"}, "motor");
      auto& p = e.config.motor;
      if (m["inertia"]) p.inertia_kg_m2 = number(source, m["inertia"], "inertia", 0, false);
      if (m["resistance"]) p.resistance_ohm = number(source, m["resistance"], "resistance", 0, true);
      if (m["torque_constant"]) p.torque_constant_nm_a = number(source, m["torque_constant"], "torque_constant", 0, false);
      if (m["viscous"]) p.viscous_nm_s_rad = number(source, m["viscous"], "viscous", 0, true);
      if (m["coulomb"]) p.coulomb_nm = number(source, m["coulomb"], "coulomb", 0, true);
      if (m["load"]) p.load_nm = m["load"].as<double>();
      if (m["current_limit"]) p.current_limit_a = number(source, m["current_limit"], "current_limit", 0, false);
    }
    out.push_back(e);
  }
  return out;
}

std::vector<DriveEntry> load_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read " + path);
  std::stringstream s;
  s << in.rdbuf();
  return parse_config(s.str(), path);
}

}  // namespace joule::vdrive
