// SPDX-License-Identifier: Apache-2.0
#include "joule/config/strict_yaml.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace joule::config {
namespace {

std::string shortest(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// The unit of a key's value, as the configuration reference gives it (" ms", " rad/s³"), from
// its last part: a unit suffix (_ms, _us, _s) or a quantity's name. Empty for counts.
std::string unit_of(const std::string& key) {
  std::string last = key.substr(key.find_last_of('.') == std::string::npos ? 0 : key.find_last_of('.') + 1);
  const auto ends = [&last](const char* suffix) {
    const std::string x(suffix);
    return last.size() > x.size() && last.compare(last.size() - x.size(), x.size(), x) == 0;
  };
  if (ends("_ms")) return " ms";
  if (ends("_us")) return " µs";
  if (ends("_s")) return " s";
  static const std::pair<const char*, const char*> named[] = {
      {"velocity", " rad/s"},      {"acceleration", " rad/s²"},
      {"jerk", " rad/s³"},         {"deceleration", " rad/s²"},
      {"speed_search", " rad/s"},  {"speed_zero", " rad/s"},
      {"position_min", " rad"},    {"position_max", " rad"},
      {"following_error", " rad"}, {"position_tolerance", " rad"},
      {"offset", " rad"},          {"current", " A"},
      {"rated_current", " A"},     {"inertia", " kg·m²"},
      {"resistance", " Ω"},        {"torque_constant", " N·m/A"},
      {"viscous", " N·m·s/rad"},   {"constant_torque", " N·m"},
      {"standby_power", " W"},     {"bitrate", " bit/s"},
      {"travel", " rad"},          {"gear_ratio", ""},
  };
  for (const auto& [name, unit] : named) {
    if (last == name) return unit;
  }
  return "";
}

}  // namespace

YAML::Node StrictYaml::parse(const std::string& text) const {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(source_ + ":" + std::to_string(e.mark.line + 1) + ":" + std::to_string(e.mark.column + 1) + ": " +
                      e.msg);
  }
}

std::string StrictYaml::read_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read " + path + ": " + std::strerror(errno));
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void StrictYaml::fail(const YAML::Node& n, const std::string& what) const {
  const YAML::Mark m = n.Mark();
  throw ConfigError(source_ + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1) + ": " + what);
}

void StrictYaml::keys(const YAML::Node& map, const std::string& where, const std::set<std::string>& allowed) const {
  if (!map.IsMap()) fail(map, where + " must be a mapping of keys");
  for (const auto& kv : map) {
    const std::string key = kv.first.as<std::string>();
    if (allowed.count(key) != 0) continue;
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    fail(kv.first, "unknown key '" + key + "' in " + where + " (expected one of: " + list + ")");
  }
}

double StrictYaml::any_number(const YAML::Node& n, const std::string& key) const {
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    fail(n, key + ": expected a number, got '" + scalar(n) + "'");
  }
  if (!std::isfinite(v)) fail(n, key + " = " + scalar(n) + " is not a finite number");
  return v;
}

double StrictYaml::number(const YAML::Node& n, const std::string& key, double lo, double hi) const {
  const double v = any_number(n, key);
  if (v < lo || v > hi) {
    const std::string unit = unit_of(key);
    fail(n, key + " = " + scalar(n) + unit + " is outside " + shortest(lo) + ".." + shortest(hi) + unit);
  }
  return v;
}

double StrictYaml::above(const YAML::Node& n, const std::string& key, double min) const {
  const double v = any_number(n, key);
  if (v <= min) fail(n, key + " = " + scalar(n) + unit_of(key) + " must be > " + shortest(min) + unit_of(key));
  return v;
}

double StrictYaml::at_least(const YAML::Node& n, const std::string& key, double min) const {
  const double v = any_number(n, key);
  if (v < min) fail(n, key + " = " + scalar(n) + unit_of(key) + " must be >= " + shortest(min) + unit_of(key));
  return v;
}

long StrictYaml::integer(const YAML::Node& n, const std::string& key, long lo, long hi) const {
  const double v = number(n, key, static_cast<double>(lo), static_cast<double>(hi));
  if (v != std::floor(v)) fail(n, key + " = " + scalar(n) + " must be a whole number");
  return static_cast<long>(v);
}

std::uint32_t StrictYaml::u32(const YAML::Node& n, const std::string& key) const {
  const std::string t = n.IsScalar() ? n.as<std::string>() : std::string();
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = t.empty() ? 0 : std::strtoull(t.c_str(), &end, 0);
  if (t.empty() || t[0] == '-' || errno != 0 || end == nullptr || *end != '\0' || v > 0xFFFFFFFFULL) {
    fail(n, key + " = " + scalar(n) + ": expected a 32-bit number (decimal or 0x hex)");
  }
  return static_cast<std::uint32_t>(v);
}

std::string StrictYaml::text(const YAML::Node& n, const std::string& key) const {
  if (!n.IsScalar()) fail(n, key + ": expected a string");
  return n.as<std::string>();
}

bool StrictYaml::boolean(const YAML::Node& n, const std::string& key) const {
  try {
    return n.as<bool>();
  } catch (const YAML::Exception&) {
    fail(n, key + ": expected true or false, got '" + scalar(n) + "'");
  }
}

std::string StrictYaml::scalar(const YAML::Node& n) {
  return n.IsScalar() ? n.as<std::string>() : std::string("(not a value)");
}

}  // namespace joule::config
