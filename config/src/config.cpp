// SPDX-License-Identifier: Apache-2.0
#include "joule/config/config.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/eds.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/config/strict_yaml.hpp"
#include "joule/drives/eds_check.hpp"

namespace joule::config {
namespace {

using Reader = StrictYaml;

// A CiA 301 bit rate, in bit/s or as the reference writes them: 10k 20k 50k 125k 250k 500k 800k 1M.
unsigned bitrate(const Reader& r, const YAML::Node& n, const std::string& key) {
  static const std::set<unsigned> standard{10000, 20000, 50000, 125000, 250000, 500000, 800000, 1000000};
  const std::string text = n.IsScalar() ? n.as<std::string>() : std::string();
  const char last = text.empty() ? '\0' : text.back();
  const unsigned scale = last == 'k' || last == 'K' ? 1000U : last == 'M' ? 1000000U : 1U;
  const std::string digits = scale == 1 ? text : text.substr(0, text.size() - 1);
  const bool whole = !digits.empty() && digits.size() <= 7 &&
                     std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
  const unsigned long v = whole ? std::stoul(digits) * scale : 0;
  if (!whole || standard.count(static_cast<unsigned>(v)) == 0)
    r.fail(n, key + " = " + (text.empty() ? std::string("(not a value)") : text) +
                  " is not a CiA 301 bit rate (10k, 20k, 50k, 125k, 250k, 500k, 800k, 1M, or the same in bit/s)");
  return static_cast<unsigned>(v);
}

// `key` names the bus in messages: "bus" for the single one, "buses[i]" in the list (which
// also has `name`).
void read_bus(const Reader& r, const YAML::Node& n, BusConfig& b, const std::string& key) {
  const bool listed = key != "bus";
  if (!n.IsMap()) r.fail(n, key + ": expected a mapping (interface, bitrate, sync_period_ms, ...)");
  std::set<std::string> allowed{"interface",           "bitrate",        "sync_period_ms",
                                "boot_timeout_ms",     "sdo_timeout_ms", "master_node_id",
                                "master_heartbeat_ms", "sync",           "sync_counter"};
  if (listed) allowed.insert("name");
  r.keys(n, key, allowed);
  if (n["sync"]) {
    const std::string v = r.text(n["sync"], key + ".sync");
    if (v == "auto")
      b.sync = BusConfig::SyncSource::kAuto;
    else if (v == "kernel")
      b.sync = BusConfig::SyncSource::kKernel;
    else if (v == "user")
      b.sync = BusConfig::SyncSource::kUser;
    else
      r.fail(n["sync"], key + ".sync = " + v + ": expected auto, kernel (CAN_BCM) or user");
  }
  if (n["sync_counter"]) {
    b.sync_counter = static_cast<unsigned>(r.integer(n["sync_counter"], key + ".sync_counter", 0, 240));
    if (b.sync_counter == 1)
      r.fail(n["sync_counter"], key + ".sync_counter = 1: the counter's overflow is 2..240, or 0 for none");
  }
  if (n["master_node_id"])
    b.master_node_id = static_cast<unsigned>(r.integer(n["master_node_id"], key + ".master_node_id", 1, 127));
  if (n["master_heartbeat_ms"]) {
    b.master_heartbeat =
        std::chrono::milliseconds{r.integer(n["master_heartbeat_ms"], key + ".master_heartbeat_ms", 0, 20000)};
  }
  if (n["interface"]) b.interface = r.text(n["interface"], key + ".interface");
  b.name = b.interface;
  if (listed) {
    if (!n["name"]) r.fail(n, key + " needs 'name' (what its axes' bus: names)");
    b.name = r.text(n["name"], key + ".name");
    const bool word = !b.name.empty() && b.name.size() <= 32 && std::all_of(b.name.begin(), b.name.end(), [](char ch) {
      return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-';
    });
    if (!word) r.fail(n["name"], key + ".name = '" + b.name + "': expected 1..32 letters, digits, '_' or '-'");
  }
  if (b.interface.empty() || b.interface.size() > 15) r.fail(n, key + ".interface must have 1..15 characters");
  if (n["bitrate"]) {
    b.bitrate = bitrate(r, n["bitrate"], key + ".bitrate");
  }
  if (n["sync_period_ms"]) {
    b.sync_period = std::chrono::microseconds{
        std::lround(r.number(n["sync_period_ms"], key + ".sync_period_ms", 0.25, 1000) * 1000.0)};
  }
  if (n["boot_timeout_ms"])
    b.boot_timeout = std::chrono::milliseconds{r.integer(n["boot_timeout_ms"], key + ".boot_timeout_ms", 1, 600000)};
  if (n["sdo_timeout_ms"])
    b.sdo_timeout = std::chrono::milliseconds{r.integer(n["sdo_timeout_ms"], key + ".sdo_timeout_ms", 1, 60000)};
  if (b.simulated() && b.sync == BusConfig::SyncSource::kKernel) {
    r.fail(n["sync"],
           key + ".sync = kernel needs a CAN interface; the simulated bus (interface: sim) has jouled's own SYNC");
  }
}

// The methods CiA 402 defines: 1-14 (limit or home switch and index), 17-30 (the same without
// the index), 33-34 (the index), 35 and 37 (the present position).
bool cia402_homing_method(long long m) {
  return (m >= 1 && m <= 14) || (m >= 17 && m <= 30) || (m >= 33 && m <= 35) || m == 37;
}

void read_homing(const Reader& r, const YAML::Node& h, AxisConfig& a) {
  r.keys(h, "homing", {"method", "speed_search", "speed_zero", "acceleration", "offset", "timeout_ms", "on_start"});
  HomingConfig c;
  if (!h["method"])
    r.fail(h, "homing: method is required (0x6098: e.g. 1 negative limit switch and index, 19 home switch, 37 here)");
  const long long m = r.integer(h["method"], "homing.method", -128, 127);
  if (!cia402_homing_method(m))
    r.fail(h["method"],
           "homing.method = " + std::to_string(m) + ": expected a CiA 402 method (1-14, 17-30, 33, 34, 35 or 37)");
  c.method = static_cast<int>(m);
  const bool moves = homing_moves(c.method);
  auto speed = [&](const char* key, double& out) {
    const std::string name = std::string("homing.") + key;
    if (!h[key]) {
      if (moves)
        r.fail(h, "homing: " + std::string(key) + " (rad/s at the axis) is required for method " + std::to_string(m));
      return;
    }
    out = r.above(h[key], name, 0);
    if (a.limits.motion.has_velocity() && out > a.limits.motion.velocity)
      r.fail(h[key], name + " = " + profiles::format_number(out) + " rad/s is above limits.velocity (" +
                         profiles::format_number(a.limits.motion.velocity) + ")");
  };
  speed("speed_search", c.speed_search_rad_s);
  speed("speed_zero", c.speed_zero_rad_s);
  if (h["acceleration"]) {
    c.acceleration_rad_s2 = r.above(h["acceleration"], "homing.acceleration", 0);
    if (a.limits.motion.has_acceleration() && c.acceleration_rad_s2 > a.limits.motion.acceleration)
      r.fail(h["acceleration"], "homing.acceleration = " + profiles::format_number(c.acceleration_rad_s2) +
                                    " rad/s^2 is above limits.acceleration (" +
                                    profiles::format_number(a.limits.motion.acceleration) + ")");
  } else if (moves) {
    r.fail(h, "homing: acceleration (rad/s^2 at the axis) is required for method " + std::to_string(m));
  }
  if (h["offset"]) c.offset_rad = r.number(h["offset"], "homing.offset", -1e9, 1e9);
  if (h["timeout_ms"])
    c.timeout = std::chrono::milliseconds{r.integer(h["timeout_ms"], "homing.timeout_ms", 100, 3600000)};
  if (h["on_start"]) c.on_start = r.boolean(h["on_start"], "homing.on_start");
  a.homing = c;
}

// motor: the model, the rating, standby power (torque_constant required).
void read_motor(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (const YAML::Node m = n["motor"]) {
    r.keys(
        m, "motor",
        {"inertia", "resistance", "torque_constant", "rated_current", "viscous", "constant_torque", "standby_power"});
    auto& p = a.motor.model;
    if (m["inertia"]) p.inertia_kg_m2 = r.number(m["inertia"], "motor.inertia", 0, 1e3);
    if (m["resistance"]) p.resistance_ohm = r.number(m["resistance"], "motor.resistance", 0, 1e4);
    if (m["torque_constant"])
      p.torque_constant_nm_a = r.number(m["torque_constant"], "motor.torque_constant", 1e-9, 1e3);
    if (m["rated_current"]) a.motor.rated_current_a = r.number(m["rated_current"], "motor.rated_current", 0, 1e4);
    if (m["viscous"]) p.viscous_nm_s_rad = r.number(m["viscous"], "motor.viscous", 0, 1e3);
    if (m["constant_torque"]) p.constant_torque_nm = r.number(m["constant_torque"], "motor.constant_torque", 0, 1e4);
    if (m["standby_power"]) p.standby_power_w = r.number(m["standby_power"], "motor.standby_power", 0, 1e6);
  } else {
    r.fail(n, "axis '" + a.name + "' needs 'motor' (at least inertia, resistance, torque_constant)");
  }
  if (a.motor.model.torque_constant_nm_a <= 0) r.fail(n["motor"], "motor.torque_constant is required and must be > 0");
}

// limits: position range, velocity, acceleration, jerk, current, following error, duration.
void read_limits(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (const YAML::Node l = n["limits"]) {
    r.keys(l, "limits",
           {"position_min", "position_max", "velocity", "acceleration", "jerk", "current", "following_error",
            "max_duration_s"});
    if (l["position_min"]) a.limits.position_min_rad = r.number(l["position_min"], "limits.position_min", -1e12, 1e12);
    if (l["position_max"]) a.limits.position_max_rad = r.number(l["position_max"], "limits.position_max", -1e12, 1e12);
    if (a.limits.position_min_rad >= a.limits.position_max_rad)
      r.fail(l, "limits.position_min must be below limits.position_max");
    if (l["velocity"]) a.limits.motion.velocity = r.number(l["velocity"], "limits.velocity", 1e-9, 1e9);
    if (l["acceleration"])
      a.limits.motion.acceleration = r.number(l["acceleration"], "limits.acceleration", 1e-9, 1e12);
    if (l["jerk"]) a.limits.motion.jerk = r.number(l["jerk"], "limits.jerk", 1e-9, 1e15);
    if (l["current"]) a.limits.current_a = r.number(l["current"], "limits.current", 1e-9, 1e4);
    if (l["max_duration_s"])
      a.limits.max_duration_s = r.number(l["max_duration_s"], "limits.max_duration_s", 0.001, 86400);
    if (l["following_error"])
      a.limits.following_error_rad = r.number(l["following_error"], "limits.following_error", 1e-9, 1e6);
  }
}

// identity (checked at start-up), encoder_type and on_master_lost.
void read_identity_and_encoder(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (const YAML::Node id = n["identity"]) {
    r.keys(id, "identity", {"device_type", "vendor_id", "product_code", "revision", "serial"});
    if (id["device_type"]) a.identity.device_type = r.u32(id["device_type"], "identity.device_type");
    if (id["vendor_id"]) a.identity.vendor_id = r.u32(id["vendor_id"], "identity.vendor_id");
    if (id["product_code"]) a.identity.product_code = r.u32(id["product_code"], "identity.product_code");
    if (id["revision"]) a.identity.revision = r.u32(id["revision"], "identity.revision");
    if (id["serial"]) a.identity.serial = r.u32(id["serial"], "identity.serial");
  }
  if (n["encoder_type"]) {
    const std::string e = r.text(n["encoder_type"], "encoder_type");
    if (e != "absolute" && e != "incremental")
      r.fail(n["encoder_type"], "encoder_type = " + e + ": expected absolute or incremental");
    a.absolute_encoder = e == "absolute";
  }
  if (n["on_master_lost"]) {
    const std::string m = r.text(n["on_master_lost"], "on_master_lost");
    if (m == "quick_stop")
      a.on_master_lost = MasterLost::kQuickStop;
    else if (m == "disable")
      a.on_master_lost = MasterLost::kDisable;
    else if (m == "fault")
      a.on_master_lost = MasterLost::kFault;
    else if (m == "none")
      a.on_master_lost = MasterLost::kNone;
    else
      r.fail(n["on_master_lost"], "on_master_lost = " + m + ": expected quick_stop, disable, fault or none");
  }
}

// brake (who switches it, its delays) and quick_stop (deceleration, 0x605A).
void read_brake_and_quick_stop(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (const YAML::Node b = n["brake"]) {
    r.keys(b, "brake", {"control", "engage_delay_ms", "release_delay_ms"});
    if (!b["control"]) r.fail(b, "brake: control is required (drive: the drive switches the brake; jouled: 0x60FE)");
    const std::string c = r.text(b["control"], "brake.control");
    if (c == "drive")
      a.brake.control = BrakeConfig::Control::kDrive;
    else if (c == "jouled")
      a.brake.control = BrakeConfig::Control::kJouled;
    else
      r.fail(b["control"], "brake.control = " + c + ": expected drive or jouled");
    if (b["engage_delay_ms"])
      a.brake.engage_delay =
          std::chrono::milliseconds{r.integer(b["engage_delay_ms"], "brake.engage_delay_ms", 0, 10000)};
    if (b["release_delay_ms"])
      a.brake.release_delay =
          std::chrono::milliseconds{r.integer(b["release_delay_ms"], "brake.release_delay_ms", 0, 10000)};
  }
  if (const YAML::Node q = n["quick_stop"]) {
    r.keys(q, "quick_stop", {"deceleration", "option_code"});
    if (q["deceleration"]) a.quick_stop.deceleration_rad_s2 = r.above(q["deceleration"], "quick_stop.deceleration", 0);
    if (q["option_code"])
      a.quick_stop.option_code = static_cast<int>(r.integer(q["option_code"], "quick_stop.option_code", 0, 8));
  }
}

// feedback: the period-mean current object and the current sample's delay.
void read_feedback(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (const YAML::Node f = n["feedback"]) {
    r.keys(f, "feedback", {"current_mean", "current_delay_us"});
    if (f["current_mean"]) {
      const std::string text = r.text(f["current_mean"], "feedback.current_mean");
      unsigned index = 0, sub = 0;
      int used = -1;
      const bool with_sub = std::sscanf(text.c_str(), "0x%4x:%2x%n", &index, &sub, &used) == 2;
      if (!with_sub) std::sscanf(text.c_str(), "0x%4x%n", &index, &used);
      if (used != static_cast<int>(text.size()) || index < 0x2000 || index > 0xFFFF) {
        r.fail(f["current_mean"], "feedback.current_mean = " + text +
                                      ": expected a manufacturer object as 0xIIII:SS (0x2000..0xFFFF), e.g. 0x2010:00");
      }
      a.current_mean_index = static_cast<std::uint16_t>(index);
      a.current_mean_sub = static_cast<std::uint8_t>(sub);
    }
    if (f["current_delay_us"])
      a.current_delay_s = r.number(f["current_delay_us"], "feedback.current_delay_us", 0, 1e5) * 1e-6;
  }
}

// Tolerances, timeouts, and the default profile kind and timing.
void read_timing(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (n["position_tolerance"])
    a.position_tolerance_rad = r.number(n["position_tolerance"], "position_tolerance", 1e-9, 1e3);
  if (n["settle_timeout_ms"])
    a.settle_timeout = std::chrono::milliseconds{r.integer(n["settle_timeout_ms"], "settle_timeout_ms", 0, 60000)};
  if (n["feedback_timeout_ms"])
    a.feedback_timeout =
        std::chrono::milliseconds{r.integer(n["feedback_timeout_ms"], "feedback_timeout_ms", 1, 60000)};
  if (n["heartbeat_timeout_ms"])
    a.heartbeat_timeout =
        std::chrono::milliseconds{r.integer(n["heartbeat_timeout_ms"], "heartbeat_timeout_ms", 1, 60000)};
  if (n["profile"]) {
    const std::string k = r.text(n["profile"], "profile");
    const auto kind = profiles::parse_kind(k);
    if (!kind)
      r.fail(n["profile"],
             "profile = " + k + ": expected parabolic, trapezoid, quadratic-spline, s-curve, as-curve or optimal");
    a.profile = *kind;
  }
  if (n["timing"]) {
    const std::string t = r.text(n["timing"], "timing");
    if (t == "optimal")
      a.timing = profiles::TimingMode::kOptimal;
    else if (t == "paper")
      a.timing = profiles::TimingMode::kPaper;
    else
      r.fail(n["timing"], "timing = " + t + ": expected optimal or paper");
  }
}

// mode: pp: a trapezoid, or an S-curve on the drive's jerk-limited ramp (runs_on_profile_jerk).
void check_profile_position(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  if (!n["profile"]) {
    a.profile = profiles::Kind::kTrapezoid;
  } else if (a.profile != profiles::Kind::kTrapezoid && !runs_on_profile_jerk(a.profile)) {
    r.fail(n["profile"], "axis '" + a.name + "': profile " + std::string(profiles::to_string(a.profile)) +
                             " cannot run in mode pp: the drive's own generator runs a trapezoid (0x6081 profile "
                             "velocity, 0x6083/0x6084 acceleration and deceleration) or, on its jerk-limited ramp "
                             "(0x6086, 0x60A4 profile jerk), an s-curve or a quadratic-spline; use one of those, or "
                             "mode csp or csv for the other kinds");
  }
  if (a.limits.motion.has_jerk() && a.profile == profiles::Kind::kTrapezoid) {
    r.fail(n["limits"]["jerk"], "axis '" + a.name +
                                    "': limits.jerk cannot be held by a trapezoid in mode pp: its acceleration "
                                    "steps; use profile: s-curve (the drive's jerk-limited ramp, 0x60A4), or remove "
                                    "limits.jerk");
  }
}

void read_axis(const Reader& r, const YAML::Node& n, AxisConfig& a) {
  r.keys(n, "an axis",
         {"name",
          "bus",
          "node",
          "mode",
          "eds",
          "encoder_increments",
          "gear_ratio",
          "motor",
          "limits",
          "heartbeat_timeout_ms",
          "feedback_timeout_ms",
          "profile",
          "timing",
          "position_tolerance",
          "settle_timeout_ms",
          "velocity_commands",
          "feedback",
          "on_master_lost",
          "encoder_type",
          "identity",
          "brake",
          "quick_stop",
          "homing",
          "energy",
          "dc_bus"});
  if (!n["name"]) r.fail(n, "an axis needs 'name'");
  if (!n["node"]) r.fail(n, "an axis needs 'node' (1..127)");
  a.name = r.text(n["name"], "name");
  a.node = static_cast<unsigned>(r.integer(n["node"], "node", 1, 127));
  if (n["mode"]) {
    const std::string m = r.text(n["mode"], "mode");
    if (m == "csp")
      a.mode = drives::StreamMode::kCsp;
    else if (m == "csv")
      a.mode = drives::StreamMode::kCsv;
    else if (m == "pp")
      a.mode = drives::StreamMode::kPp;
    else
      r.fail(n["mode"], "mode = " + m + ": expected csp, csv or pp");
  }
  if (n["eds"]) a.eds = r.text(n["eds"], "eds");
  if (n["encoder_increments"]) a.encoder_increments = r.number(n["encoder_increments"], "encoder_increments", 1, 1e12);
  if (n["gear_ratio"]) a.gear_ratio = r.number(n["gear_ratio"], "gear_ratio", 1e-6, 1e6);
  a.motor.model.gear_ratio = a.gear_ratio;
  read_motor(r, n, a);
  read_limits(r, n, a);
  read_identity_and_encoder(r, n, a);
  read_brake_and_quick_stop(r, n, a);
  if (const YAML::Node h = n["homing"]) read_homing(r, h, a);
  if (const YAML::Node v = n["velocity_commands"]) {
    r.keys(v, "velocity_commands", {"timeout_ms", "acceleration"});
    if (v["timeout_ms"])
      a.velocity_commands.timeout =
          std::chrono::milliseconds{r.integer(v["timeout_ms"], "velocity_commands.timeout_ms", 1, 60000)};
    if (v["acceleration"])
      a.velocity_commands.acceleration_rad_s2 = r.above(v["acceleration"], "velocity_commands.acceleration", 0);
  }
  read_feedback(r, n, a);
  read_timing(r, n, a);
  if (a.mode == drives::StreamMode::kPp) check_profile_position(r, n, a);
}

// bus: or buses: (names and interfaces unique).
void read_buses(const Reader& r, const YAML::Node& root, Config& c) {
  if (root["bus"] && root["buses"]) r.fail(root["buses"], "bus and buses: give one bus as bus: or a list as buses:");
  if (root["bus"]) read_bus(r, root["bus"], c.buses.front(), "bus");
  if (const YAML::Node list = root["buses"]) {
    if (!list.IsSequence() || list.size() == 0 || list.size() > kMaxBuses)
      r.fail(list, "buses: expected a list of 1.." + std::to_string(kMaxBuses) + " buses (name, interface, ...)");
    c.buses.clear();
    std::set<std::string> bus_names, interfaces;
    for (std::size_t i = 0; i < list.size(); ++i) {
      BusConfig b;
      read_bus(r, list[i], b, "buses[" + std::to_string(i) + "]");
      if (!bus_names.insert(b.name).second) r.fail(list[i]["name"], "bus name '" + b.name + "' is used twice");
      if (!b.simulated() && !interfaces.insert(b.interface).second)
        r.fail(list[i]["interface"], "interface " + b.interface + " is given to two buses");
      c.buses.push_back(std::move(b));
    }
  }
}

// The axis's EDS (relative to base_dir): the identity it names, what the drive offers, and the
// cycle's PDO mappings checked against it.
void read_eds(const Reader& r, const YAML::Node& n, AxisConfig& a, const std::string& base_dir) {
  if (a.eds.front() != '/' && !base_dir.empty()) a.eds = base_dir + "/" + a.eds;
  canopen::Eds eds;
  try {
    eds = canopen::Eds::load(a.eds);
  } catch (const canopen::EdsError& e) {
    r.fail(n["eds"], std::string("eds: ") + e.what());
  }
  // The EDS names the drive the axis is for: its identity is checked at start-up as well.
  const std::pair<const char*, std::optional<std::uint32_t>*> from_eds[] = {{"VendorNumber", &a.identity.vendor_id},
                                                                            {"ProductNumber", &a.identity.product_code},
                                                                            {"RevisionNumber", &a.identity.revision}};
  for (const auto& [key, field] : from_eds) {
    const std::string v = eds.device_info(key);
    if (v.empty()) continue;
    char* end = nullptr;
    const unsigned long long value = std::strtoull(v.c_str(), &end, 0);
    if (end == v.c_str() || *end != '\0' || value == 0 || value > 0xFFFFFFFFULL) continue;  // 0: not given
    if (*field && **field != value) {
      char b[240];
      std::snprintf(b, sizeof b, "axis '%s': identity says 0x%08X but the EDS's %s is 0x%08llX", a.name.c_str(),
                    **field, key, value);
      r.fail(n["eds"], b);
    }
    *field = static_cast<std::uint32_t>(value);
  }
  drives::EdsNeeds needs;
  needs.node = static_cast<canopen::NodeId>(a.node);
  needs.mode = a.mode;
  needs.current_mean_index = a.current_mean_index;
  needs.current_mean_sub = a.current_mean_sub;
  needs.rated_current_configured = a.motor.rated_current_a > 0;
  needs.brake_output = a.brake.control == BrakeConfig::Control::kJouled;
  needs.homing = a.homing.has_value();
  needs.profile_jerk =
      a.mode == drives::StreamMode::kPp && (runs_on_profile_jerk(a.profile) || a.limits.motion.has_jerk());
  drives::EdsFit fit = drives::check_eds(eds, needs);
  if (!fit.problems.empty()) {
    // Everything that does not fit, what the drive offers, and the mode that would work.
    std::string all;
    for (const auto& p : fit.problems) all += "\n  " + p;
    all += "\nwhat the drive offers:";
    for (const auto& f : fit.features) all += "\n  " + f;
    std::string works;
    for (drives::StreamMode m : fit.working_modes) works += (works.empty() ? "" : " or ") + std::string(to_string(m));
    all += works.empty() ? "\nno mode jouled runs (csp, csv, pp) fits this drive as its EDS describes it"
                         : "\nmode: " + works + " would work";
    r.fail(n["eds"], "axis '" + a.name + "': mode " + std::string(to_string(a.mode)) + " does not fit " + a.eds + " (" +
                         std::to_string(fit.problems.size()) + (fit.problems.size() == 1 ? " problem" : " problems") +
                         "):" + all);
  }
  a.eds_features = std::move(fit.features);
  a.pdo_layout = fit.layout;
  a.profile_jerk_subs = fit.profile_jerk_subs;
}

// energy: what each move's plan minimises (the file's energy: is every axis's default, an axis's
// own energy: overrides it key by key): objective copper (the paper's, the default) or battery,
// the efficiencies the battery's energy counts, and the standby power (as motor.standby_power).
struct EnergySettings {
  profiles::Objective objective = profiles::Objective::kCopper;
  double regen_efficiency = 1.0, motoring_efficiency = 1.0;
  bool regen_given = false;  // said in the file (a brake resistor's supply takes nothing back)
  std::optional<double> standby_power_w;
};

void read_energy(const Reader& r, const YAML::Node& e, const std::string& where, EnergySettings& out) {
  if (!e.IsMap())
    r.fail(e, where + ": expected a mapping (objective, regen_efficiency, motoring_efficiency, standby_power)");
  r.keys(e, where, {"objective", "regen_efficiency", "motoring_efficiency", "standby_power"});
  if (e["objective"]) {
    const std::string o = r.text(e["objective"], where + ".objective");
    if (o == "copper")
      out.objective = profiles::Objective::kCopper;
    else if (o == "battery")
      out.objective = profiles::Objective::kBattery;
    else
      r.fail(e["objective"], where + ".objective = " + o + ": expected copper or battery");
  }
  if (e["regen_efficiency"]) {
    out.regen_efficiency = r.number(e["regen_efficiency"], where + ".regen_efficiency", 0, 1);
    out.regen_given = true;
  }
  if (e["motoring_efficiency"]) {
    out.motoring_efficiency = r.number(e["motoring_efficiency"], where + ".motoring_efficiency", 0, 1);
    if (!(out.motoring_efficiency > 0.0))
      r.fail(e["motoring_efficiency"], where + ".motoring_efficiency = 0: expected 0 < motoring_efficiency <= 1");
  }
  if (e["standby_power"]) out.standby_power_w = r.number(e["standby_power"], where + ".standby_power", 0, 1e6);
}

void apply_energy(const Reader& r, const YAML::Node& n, const EnergySettings& machine, AxisConfig& a,
                  const std::vector<DcBusConfig>& dc_buses) {
  EnergySettings e = machine;
  if (const YAML::Node own = n["energy"]) read_energy(r, own, "energy", e);
  if (a.dc_bus != kNoDcBus && dc_buses[a.dc_bus].brake_resistor) {
    // Braking power the other axes do not take is burnt: none goes back to the supply.
    if (e.regen_given && e.regen_efficiency > 0.0) {
      r.fail(n["dc_bus"], "axis '" + a.name + "': dc bus '" + dc_buses[a.dc_bus].name +
                              "' has a brake resistor, which burns braking energy, but regen_efficiency is " +
                              profiles::format_number(e.regen_efficiency) +
                              "; set it to 0 or leave it out (or brake_resistor: false for a supply that takes "
                              "energy back)");
    }
    e.regen_efficiency = 0.0;
  }
  profiles::Motor& m = a.motor.model;
  m.objective = e.objective;
  m.regen_efficiency = e.regen_efficiency;
  m.motoring_efficiency = e.motoring_efficiency;
  const bool motor_standby = n["motor"] && n["motor"]["standby_power"];
  if (n["energy"] && n["energy"]["standby_power"] && motor_standby) {
    r.fail(n["energy"]["standby_power"],
           "axis '" + a.name + "': standby_power is given in motor: and in energy:; give it in one place");
  }
  if (e.standby_power_w && !motor_standby) m.standby_power_w = *e.standby_power_w;
}

// dc_buses: a list of {name, brake_resistor, stagger}; the axes name theirs with dc_bus.
void read_dc_buses(const Reader& r, const YAML::Node& root, Config& c) {
  const YAML::Node list = root["dc_buses"];
  if (!list) return;
  if (!list.IsSequence() || list.size() == 0)
    r.fail(list, "dc_buses: expected a list of supplies, e.g. [{name: battery, brake_resistor: false}]");
  if (list.size() > kMaxDcBuses)
    r.fail(list, "dc_buses: at most " + std::to_string(kMaxDcBuses) + ", got " + std::to_string(list.size()));
  for (const YAML::Node& n : list) {
    if (!n.IsMap()) r.fail(n, "dc_buses: each entry is a mapping {name, brake_resistor, stagger}");
    r.keys(n, "a dc bus", {"name", "brake_resistor", "stagger"});
    if (!n["name"]) r.fail(n, "a dc bus needs 'name'");
    DcBusConfig d;
    d.name = r.text(n["name"], "name");
    for (const DcBusConfig& o : c.dc_buses) {
      if (o.name == d.name) r.fail(n["name"], "dc bus name '" + d.name + "' is used twice");
    }
    if (n["brake_resistor"]) d.brake_resistor = r.boolean(n["brake_resistor"], "brake_resistor");
    if (n["stagger"]) d.stagger = r.boolean(n["stagger"], "stagger");
    c.dc_buses.push_back(d);
  }
}

// Each dc bus has axes, and they agree on the supply's efficiencies.
void check_dc_buses(const Reader& r, const YAML::Node& root, Config& c) {
  for (std::size_t i = 0; i < c.axes.size(); ++i) {
    if (c.axes[i].dc_bus != kNoDcBus) c.dc_buses[c.axes[i].dc_bus].axes.push_back(i);
  }
  for (DcBusConfig& d : c.dc_buses) {
    if (d.axes.empty())
      r.fail(root["dc_buses"], "dc bus '" + d.name + "' has no axis (give axes dc_bus: " + d.name + ")");
    const profiles::Motor& first = c.axes[d.axes.front()].motor.model;
    d.regen_efficiency = first.regen_efficiency;
    d.motoring_efficiency = first.motoring_efficiency;
    for (const std::size_t i : d.axes) {
      const profiles::Motor& m = c.axes[i].motor.model;
      if (m.regen_efficiency != d.regen_efficiency || m.motoring_efficiency != d.motoring_efficiency) {
        r.fail(root["axes"], "axes '" + c.axes[d.axes.front()].name + "' and '" + c.axes[i].name + "' share dc bus '" +
                                 d.name +
                                 "' but not its efficiencies (regen_efficiency, motoring_efficiency): one supply has "
                                 "one; give them in the file's energy: or the same in each axis's");
      }
    }
  }
}

// axes: each read, placed on its bus (nodes and names unique, not jouled's own), its EDS checked.
void read_axes(const Reader& r, const YAML::Node& root, Config& c, const std::string& base_dir) {
  const YAML::Node axes = root["axes"];
  if (!axes || !axes.IsSequence() || axes.size() == 0)
    r.fail(axes ? axes : root, "axes: expected a list of at least one axis");
  if (axes.size() > kMaxAxes)
    r.fail(axes, "axes: at most " + std::to_string(kMaxAxes) + " axes, got " + std::to_string(axes.size()));
  std::map<std::pair<std::size_t, unsigned>, std::string> nodes;  // per bus: the axis on each node
  std::set<std::string> names;
  EnergySettings machine;
  if (const YAML::Node e = root["energy"]) read_energy(r, e, "energy", machine);
  for (const YAML::Node& n : axes) {
    AxisConfig a;
    read_axis(r, n, a);
    if (const YAML::Node d = n["dc_bus"]) {
      const std::string name = r.text(d, "dc_bus");
      const auto it =
          std::find_if(c.dc_buses.begin(), c.dc_buses.end(), [&](const DcBusConfig& x) { return x.name == name; });
      if (it == c.dc_buses.end()) {
        std::string known;
        for (const auto& x : c.dc_buses) known += (known.empty() ? "" : ", ") + x.name;
        r.fail(d, "axis '" + a.name + "': dc bus '" + name +
                      "' is not configured (dc_buses: " + (known.empty() ? "none" : known) + ")");
      }
      a.dc_bus = static_cast<std::size_t>(it - c.dc_buses.begin());
    }
    apply_energy(r, n, machine, a, c.dc_buses);
    if (n["bus"]) {
      const std::string b = r.text(n["bus"], "bus");
      const auto it = std::find_if(c.buses.begin(), c.buses.end(), [&](const BusConfig& x) { return x.name == b; });
      if (it == c.buses.end()) {
        std::string known;
        for (const auto& x : c.buses) known += (known.empty() ? "" : ", ") + x.name;
        r.fail(n["bus"], "axis '" + a.name + "': bus '" + b + "' is not configured (buses: " + known + ")");
      }
      a.bus = static_cast<std::size_t>(it - c.buses.begin());
    } else if (c.buses.size() > 1) {
      r.fail(n, "axis '" + a.name + "' needs 'bus' (the name of one of the buses)");
    }
    const BusConfig& bus = c.buses[a.bus];
    // The simulated bus's drives run on a thread of jouled's that an ordinary (not real-time)
    // host can hold up for tens of milliseconds: ten periods would be a false "feedback lost".
    if (bus.simulated() && a.feedback_timeout.count() == 0) a.feedback_timeout = kSimulatedFeedbackTimeout;
    if (const auto [it, fresh] = nodes.emplace(std::make_pair(a.bus, a.node), a.name); !fresh) {
      r.fail(n["node"], "node " + std::to_string(a.node) + " is used by two axes on bus '" + bus.name + "': '" +
                            it->second + "' and '" + a.name + "'");
    }
    if (a.node == bus.master_node_id) {
      r.fail(n["node"], "node " + std::to_string(a.node) + " is jouled's own on bus '" + bus.name +
                            "' (master_node_id); choose another");
    }
    if (!names.insert(a.name).second) r.fail(n["name"], "axis name '" + a.name + "' is used twice");
    if (!a.eds.empty()) read_eds(r, n, a, base_dir);
    c.axes.push_back(a);
  }
}

// control:, log:, realtime: and metrics:.
void read_services(const Reader& r, const YAML::Node& root, Config& c) {
  if (const YAML::Node n = root["control"]) {
    r.keys(n, "control", {"socket", "mode", "group"});
    if (n["socket"]) c.control.socket = r.text(n["socket"], "control.socket");
    if (n["mode"]) {
      const std::string m = r.text(n["mode"], "control.mode");
      char* end = nullptr;
      const unsigned long v = std::strtoul(m.c_str(), &end, 8);
      if (m.empty() || *end != '\0' || v > 0777)
        r.fail(n["mode"], "control.mode = " + m + ": expected an octal mode such as \"0660\"");
      c.control.mode = static_cast<unsigned>(v);
    }
    if (n["group"]) c.control.group = r.text(n["group"], "control.group");
  }
  if (const YAML::Node n = root["log"]) {
    r.keys(n, "log", {"directory", "trace_csv", "trace_candump"});
    if (n["directory"]) c.log.directory = r.text(n["directory"], "log.directory");
    if (n["trace_csv"]) c.log.trace_csv = r.boolean(n["trace_csv"], "log.trace_csv");
    if (n["trace_candump"]) c.log.trace_candump = r.boolean(n["trace_candump"], "log.trace_candump");
  }
  if (const YAML::Node n = root["realtime"]) {
    r.keys(n, "realtime", {"priority", "cpu"});
    if (n["priority"]) c.realtime.priority = static_cast<int>(r.integer(n["priority"], "realtime.priority", 1, 99));
    if (n["cpu"]) c.realtime.cpu = static_cast<int>(r.integer(n["cpu"], "realtime.cpu", -1, 1023));
  }
  if (const YAML::Node n = root["metrics"]) {
    r.keys(n, "metrics", {"textfile", "period_ms"});
    if (!n["textfile"]) r.fail(n, "metrics: textfile is required (e.g. /var/lib/prometheus/node-exporter/joule.prom)");
    c.metrics.textfile = r.text(n["textfile"], "metrics.textfile");
    const std::filesystem::path file(c.metrics.textfile);
    if (!file.is_absolute() || file.extension() != ".prom")
      r.fail(n["textfile"], "metrics.textfile = " + c.metrics.textfile +
                                ": expected an absolute path ending in .prom (node-exporter reads only those)");
    if (n["period_ms"])
      c.metrics.period = std::chrono::milliseconds{r.integer(n["period_ms"], "metrics.period_ms", 100, 3600000)};
  }
}

// Each bus has an axis and room for its cycle (warned above 70 %, refused above 100 %).
void check_bus_loads(Config& c, const std::string& source) {
  for (std::size_t i = 0; i < c.buses.size(); ++i) {
    BusConfig& b = c.buses[i];
    const std::vector<std::size_t> on = c.axes_on(i);
    if (on.empty()) {
      throw ConfigError(source + ": bus '" + b.name + "' has no axis: remove it or give an axis 'bus: " + b.name + "'");
    }
    b.load = cycle_bus_load(c, i);
    char load[200];
    std::snprintf(load, sizeof load, "bus '%s' load %.0f %% (%zu axes, SYNC every %.3g ms at %u bit/s)", b.name.c_str(),
                  b.load * 100.0, on.size(), static_cast<double>(b.sync_period.count()) / 1000.0, b.bitrate);
    if (b.load > 1.0) {
      throw ConfigError(source + ": " + load + " exceeds the bus (" + std::to_string(max_axes(c, i)) +
                        " such axes fit): lengthen its sync_period_ms, raise its bitrate or use fewer axes");
    }
    if (b.load > 0.7) c.warnings.push_back(std::string(load) + " is above 70 %: SDO and EMCY traffic may be delayed");
  }
}

}  // namespace

bool runs_on_profile_jerk(profiles::Kind k) noexcept {
  return k == profiles::Kind::kSCurve || k == profiles::Kind::kQuadraticSpline;
}

std::vector<std::size_t> Config::axes_on(std::size_t bus) const {
  std::vector<std::size_t> on;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    if (axes[i].bus == bus) on.push_back(i);
  }
  return on;
}

Config parse(const std::string& text, const std::string& source, const std::string& base_dir) {
  const Reader r(source);
  const YAML::Node root = r.parse(text);
  if (!root.IsMap())
    throw ConfigError(source + ": the file must be a mapping with bus, axes, control, log, realtime, metrics");
  r.keys(root, "the file",
         {"bus", "buses", "stop_all_on_fault", "energy", "dc_buses", "axes", "control", "log", "realtime", "metrics"});
  Config c;
  read_buses(r, root, c);
  if (root["stop_all_on_fault"]) c.stop_all_on_fault = r.boolean(root["stop_all_on_fault"], "stop_all_on_fault");
  read_dc_buses(r, root, c);
  read_axes(r, root, c, base_dir);
  check_dc_buses(r, root, c);
  read_services(r, root, c);
  check_bus_loads(c, source);
  return c;
}

Config load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read the configuration file '" + path + "': " + std::strerror(errno));
  std::stringstream s;
  s << in.rdbuf();
  const auto slash = path.find_last_of('/');
  return parse(s.str(), path, slash == std::string::npos ? std::string(".") : path.substr(0, slash));
}

}  // namespace joule::config
