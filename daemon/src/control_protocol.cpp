// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/control_protocol.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "joule/canopen/hex.hpp"
#include "joule/profiles/kind.hpp"
#include "joule/profiles/waypoints.hpp"

namespace joule::daemon::protocol {
namespace {

constexpr const char* kCommands =
    "status, enable, disable, move, stop, fault-reset, confirm-position, energy, watch, unwatch, nmt, sdo-read, "
    "sdo-write, identify, home";

// A number, or a string in decimal or 0x hex.
unsigned long parse_unsigned(const Json& v, const char* what, unsigned long max) {
  unsigned long out = 0;
  if (v.is_number_unsigned()) {
    out = v.get<unsigned long>();
  } else if (v.is_string()) {
    const std::string s = v.get<std::string>();
    std::size_t end = 0;
    try {
      out = std::stoul(s, &end, 0);
    } catch (const std::logic_error&) {
      end = 0;
    }
    if (end != s.size() || s.empty()) throw std::invalid_argument(std::string(what) + " '" + s + "' is not a number");
  } else {
    throw std::invalid_argument(std::string(what) + " must be a number or a string such as \"0x6041\"");
  }
  if (out > max) {
    throw std::invalid_argument(std::string(what) + " " + std::to_string(out) + " is above " + std::to_string(max));
  }
  return out;
}

AxisMask axes_of(const Json& r, std::span<const std::string> names) {
  const AxisMask all = static_cast<AxisMask>((AxisMask{1} << names.size()) - 1);
  if (!r.contains("axes") || r["axes"].is_null()) return all;
  const Json& list = r["axes"];
  if (!list.is_array()) throw std::invalid_argument("\"axes\" must be a list of axis names");
  if (list.empty()) return all;
  AxisMask m = 0;
  for (const Json& n : list) {
    if (!n.is_string()) throw std::invalid_argument("\"axes\" must be a list of axis names");
    bool found = false;
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == n.get<std::string>()) {
        m |= AxisMask{1} << i;
        found = true;
      }
    }
    if (!found) throw std::invalid_argument("unknown axis '" + n.get<std::string>() + "'");
  }
  return m;
}

MoveCommand parse_move(const Json& r) {
  MoveCommand out;
  MoveRequest& m = out.move;
  auto targets_of = [](const Json& t, const std::string& where) {
    std::vector<MoveTarget> v;
    for (auto& [name, x] : t.items()) {
      if (!x.is_number()) throw std::invalid_argument(where + "target of '" + name + "' must be a number (rad)");
      v.push_back({name, x.get<double>()});
    }
    return v;
  };
  if (r.contains("waypoints")) {
    const Json& w = r["waypoints"];
    if (r.contains("targets"))
      throw std::invalid_argument("a move through waypoints ends at its last waypoint: give no \"targets\"");
    if (!w.is_array() || w.empty() || w.size() > profiles::kMaxWaypoints) {
      throw std::invalid_argument("waypoints must be a list of 1 to " + std::to_string(profiles::kMaxWaypoints) +
                                  " {\"at_s\": s, \"targets\": {\"axis\": rad}}");
    }
    for (std::size_t i = 0; i < w.size(); ++i) {
      const std::string where = "waypoint " + std::to_string(i + 1) + ": ";
      const Json& p = w[i];
      if (!p.is_object() || !p.contains("targets") || !p["targets"].is_object() || p["targets"].empty())
        throw std::invalid_argument(where + "needs \"targets\": {\"axis\": position_rad, ...}");
      for (auto& [k, v] : p.items()) {
        if (k != "at_s" && k != "targets")
          throw std::invalid_argument(where + "unknown key '" + k + "' (at_s, targets)");
      }
      MoveRequest::Waypoint q;
      if (p.contains("at_s")) {
        if (!p["at_s"].is_number()) throw std::invalid_argument(where + "at_s must be seconds");
        q.at_s = p["at_s"].get<double>();
      }
      q.targets = targets_of(p["targets"], where);
      m.waypoints.push_back(std::move(q));
    }
    m.targets = m.waypoints.back().targets;
  } else {
    if (!r.contains("targets") || !r["targets"].is_object() || r["targets"].empty()) {
      throw std::invalid_argument("move needs \"targets\": {\"axis\": position_rad, ...}");
    }
    m.targets = targets_of(r["targets"], "");
  }
  if (r.contains("relative") && !r["relative"].is_boolean())
    throw std::invalid_argument("relative must be true or false");
  m.relative = r.value("relative", false);
  if (r.contains("replace") && !r["replace"].is_boolean()) throw std::invalid_argument("replace must be true or false");
  m.replace = r.value("replace", false);
  if (r.contains("stagger")) {
    if (!r["stagger"].is_boolean()) throw std::invalid_argument("stagger must be true or false");
    m.stagger = r["stagger"].get<bool>();
  }
  if (r.contains("duration")) {
    const Json& d = r["duration"];
    if (d.is_number()) {
      m.duration_s = d.get<double>();
    } else if (!(d.is_string() && d.get<std::string>() == "auto")) {
      throw std::invalid_argument("duration must be seconds or \"auto\"");
    }
  }
  if (r.contains("deadline")) {
    if (!r["deadline"].is_number()) throw std::invalid_argument("deadline must be seconds");
    m.deadline_s = r["deadline"].get<double>();
    if (!(*m.deadline_s > 0) || !std::isfinite(*m.deadline_s)) throw std::invalid_argument("deadline must be > 0 s");
  }
  if (r.contains("profile")) {
    if (!r["profile"].is_string()) throw std::invalid_argument("profile must be a name");
    const auto k = profiles::parse_kind(r["profile"].get<std::string>());
    if (!k) {
      throw std::invalid_argument("profile '" + r["profile"].get<std::string>() +
                                  "': expected parabolic, trapezoid, quadratic-spline, s-curve, as-curve or optimal");
    }
    m.kind = *k;
  }
  if (r.contains("timing")) {
    const Json& t = r["timing"];
    if (t == "optimal") {
      m.timing_mode = profiles::TimingMode::kOptimal;
    } else if (t == "paper") {
      m.timing_mode = profiles::TimingMode::kPaper;
    } else if (t.is_object()) {
      profiles::Timing tm;
      for (auto& [k, v] : t.items()) {
        if (!v.is_number()) throw std::invalid_argument("timing." + k + " must be a number");
        if (k == "x1")
          tm.x1 = v.get<double>();
        else if (k == "x2")
          tm.x2 = v.get<double>();
        else if (k == "r2")
          tm.r2 = v.get<double>();
        else
          throw std::invalid_argument("timing: unknown key '" + k + "' (x1, x2, r2)");
      }
      m.timing = tm;
    } else {
      throw std::invalid_argument("timing must be \"optimal\", \"paper\" or {\"x1\":..,\"x2\":..,\"r2\":..}");
    }
  }
  if (r.contains("limits")) {
    if (!r["limits"].is_object()) throw std::invalid_argument("limits must be an object");
    for (auto& [k, v] : r["limits"].items()) {
      if (!v.is_number()) throw std::invalid_argument("limits." + k + " must be a number");
      if (k == "velocity")
        m.limits.velocity = v.get<double>();
      else if (k == "acceleration")
        m.limits.acceleration = v.get<double>();
      else if (k == "jerk")
        m.limits.jerk = v.get<double>();
      else
        throw std::invalid_argument("limits: unknown key '" + k + "' (velocity, acceleration, jerk)");
    }
  }
  if (r.contains("wait") && !r["wait"].is_boolean()) throw std::invalid_argument("wait must be true or false");
  out.wait = r.value("wait", false);
  return out;
}

// The optional "bus": a bus's name (the configuration checks it exists).
std::string parse_bus(const Json& r) {
  if (!r.contains("bus")) return {};
  const Json& b = r["bus"];
  if (!b.is_string() || b.get<std::string>().empty() || b.get<std::string>().size() > 32)
    throw std::invalid_argument("bus must be a bus's name");
  return b.get<std::string>();
}

NmtRequest parse_nmt(const Json& r) {
  const Json& command = r.contains("command") ? r["command"] : Json();
  const std::string c = command.is_string() ? command.get<std::string>() : command.is_null() ? "" : command.dump();
  NmtRequest out;
  if (c == "start")
    out.command = canopen::NmtCommand::kStart;
  else if (c == "stop")
    out.command = canopen::NmtCommand::kStop;
  else if (c == "preop")
    out.command = canopen::NmtCommand::kEnterPreOperational;
  else if (c == "reset")
    out.command = canopen::NmtCommand::kResetNode;
  else if (c == "reset-comm")
    out.command = canopen::NmtCommand::kResetCommunication;
  else
    throw std::invalid_argument("nmt command '" + c + "': expected start, stop, preop, reset or reset-comm");
  if (!r.contains("node")) throw std::invalid_argument("nmt needs \"node\": 1..127 or \"all\"");
  out.bus = parse_bus(r);
  if (r["node"] == "all") return out;
  out.node = static_cast<unsigned>(parse_unsigned(r["node"], "node", 127));  // 0 is every node, as on the bus
  return out;
}

SdoRequest parse_sdo(const Json& r, bool upload) {
  if (!r.contains("node") || !r.contains("index"))
    throw std::invalid_argument("sdo needs \"node\", \"index\", \"sub\" and \"type\"");
  SdoRequest j;
  j.bus = parse_bus(r);
  j.upload = upload;
  j.node = static_cast<canopen::NodeId>(parse_unsigned(r["node"], "node", 127));
  if (j.node == 0) throw std::invalid_argument("node must be 1..127");
  j.index = static_cast<std::uint16_t>(parse_unsigned(r["index"], "index", 0xFFFF));
  j.sub = static_cast<std::uint8_t>(r.contains("sub") ? parse_unsigned(r["sub"], "sub", 0xFF) : 0);
  const Json& type_field = r.contains("type") ? r["type"] : Json(upload ? "domain" : "");
  if (!type_field.is_string()) throw std::invalid_argument("type must be a name such as \"u16\"");
  const std::string type = type_field.get<std::string>();
  const auto t = canopen::parse_type_name(type);
  if (!t)
    throw std::invalid_argument("type '" + type + "': expected u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  j.type = *t;
  if (!upload) {
    if (!r.contains("value")) throw std::invalid_argument("sdo-write needs \"value\" (domain: hex)");
    const Json& v = r["value"];
    const std::string text = v.is_string() ? v.get<std::string>() : v.dump();
    j.data = j.type == canopen::DataType::kDomain ? from_hex(text) : canopen::encode_value(j.type, text);
  }
  return j;
}

Body parse_body(const std::string& cmd, const Json& r, std::span<const std::string> axes) {
  if (cmd == "status") return StatusRequest{};
  if (cmd == "move") return parse_move(r);
  const auto axes_command = [&](Command::Type type) {
    AxesCommand c{type, axes_of(r, axes), true};
    if (r.contains("wait") && !r["wait"].is_boolean()) throw std::invalid_argument("wait must be true or false");
    c.wait = r.value("wait", true);
    return c;
  };
  if (cmd == "stop") return axes_command(Command::Type::kStop);
  if (cmd == "enable") return axes_command(Command::Type::kEnable);
  if (cmd == "disable") return axes_command(Command::Type::kDisable);
  if (cmd == "fault-reset") return axes_command(Command::Type::kFaultReset);
  if (cmd == "confirm-position") return ConfirmPosition{axes_of(r, axes)};
  if (cmd == "velocity") {
    VelocityCommand v;
    if (!r.contains("velocities") || !r["velocities"].is_object() || r["velocities"].empty())
      throw std::invalid_argument("velocity needs \"velocities\": {\"axis\": rad/s, ...}");
    for (auto& [name, value] : r["velocities"].items()) {
      const auto it = std::find(axes.begin(), axes.end(), name);
      if (it == axes.end()) throw std::invalid_argument("unknown axis '" + name + "'");
      if (!value.is_number() || !std::isfinite(value.get<double>()))
        throw std::invalid_argument("velocity of '" + name + "' must be a number (rad/s)");
      v.velocities.emplace_back(static_cast<std::size_t>(it - axes.begin()), value.get<double>());
    }
    if (r.contains("timeout_ms")) {
      const unsigned long ms = parse_unsigned(r["timeout_ms"], "timeout_ms", 60000);
      if (ms == 0) throw std::invalid_argument("timeout_ms must be 1 .. 60000");
      v.timeout = std::chrono::milliseconds{ms};
    }
    return v;
  }
  if (cmd == "home") {
    // Named, never "all": a homing moves the axes by themselves to their switches.
    if (!r.contains("axes") || !r["axes"].is_array() || r["axes"].empty())
      throw std::invalid_argument("home needs \"axes\": the names of the axes to home");
    return Home{axes_of(r, axes)};
  }
  if (cmd == "energy")
    return EnergyQuery{r.contains("last") ? parse_unsigned(r["last"], "last", kMaxEnergyRecords) : 10};
  if (cmd == "nmt") return parse_nmt(r);
  if (cmd == "sdo-read") return parse_sdo(r, true);
  if (cmd == "sdo-write") return parse_sdo(r, false);
  if (cmd == "watch") {
    const unsigned long ms = r.contains("period_ms") ? parse_unsigned(r["period_ms"], "period_ms", 60000) : 200;
    return Watch{std::chrono::milliseconds{std::max(ms, 10UL)}};
  }
  if (cmd == "unwatch") return Unwatch{};
  if (cmd == "identify") {
    Identify out;
    if (!r.contains("axis") || !r["axis"].is_string()) throw std::invalid_argument("identify needs \"axis\": its name");
    const std::string name = r["axis"].get<std::string>();
    const auto it = std::find(axes.begin(), axes.end(), name);
    if (it == axes.end()) throw std::invalid_argument("unknown axis '" + name + "'");
    out.axis = static_cast<std::size_t>(it - axes.begin());
    if (r.contains("travel_rad")) {
      if (!r["travel_rad"].is_number()) throw std::invalid_argument("travel_rad must be a number (rad)");
      out.travel_rad = r["travel_rad"].get<double>();
      if (!(out.travel_rad > 0 && out.travel_rad <= 1e6))
        throw std::invalid_argument("travel_rad must be in (0, 1e6] rad");
    }
    if (r.contains("apply") && !r["apply"].is_boolean()) throw std::invalid_argument("apply must be true or false");
    out.apply = r.value("apply", false);
    return out;
  }
  throw std::invalid_argument("unknown cmd '" + cmd + "': " + kCommands);
}

}  // namespace

bool allowed_while_stopping(std::string_view cmd) noexcept {
  return cmd == "status" || cmd == "energy" || cmd == "watch" || cmd == "unwatch";
}

Parsed parse_request(std::string_view line, std::span<const std::string> axes) {
  Parsed out;
  if (line.find_first_not_of(" \t") == std::string_view::npos) return out;
  const Json r = Json::parse(line, nullptr, false);
  if (r.is_discarded()) {
    out.error_reply = error_body("not JSON: expected one object per line, e.g. {\"id\":1,\"cmd\":\"status\"}");
    return out;
  }
  if (!r.is_object()) {
    out.error_reply = error_body("a request must be a JSON object");
    return out;
  }
  Json id = r.contains("id") ? r["id"] : Json();
  if (!r.contains("cmd") || !r["cmd"].is_string()) {
    Json e = error_body(std::string("missing \"cmd\": ") + kCommands);
    if (!id.is_null()) e["id"] = id;
    out.error_reply = std::move(e);
    return out;
  }
  out.cmd = r["cmd"].get<std::string>();
  try {
    out.request = Request{id, out.cmd, parse_body(out.cmd, r, axes)};
  } catch (const std::exception& e) {
    Json body = error_body(e.what());
    if (!id.is_null()) body["id"] = id;
    out.error_reply = std::move(body);
  }
  return out;
}

std::string reply_line(const Json& id, const Json& body) {
  Json out = Json::object();
  if (!id.is_null()) out["id"] = id;
  for (auto& [k, v] : body.items()) out[k] = v;
  return out.dump(-1, ' ', false, Json::error_handler_t::replace);
}

Json error_body(const std::string& message) { return {{"ok", false}, {"error", message}}; }

Json refused_body(const MoveRefused& refused) {
  Json body = error_body(refused.what());
  if (refused.minimum_duration_s()) body["minimum_duration_s"] = *refused.minimum_duration_s();
  if (!refused.binding_limit().empty()) body["binding_limit"] = refused.binding_limit();
  return body;
}

Json oversized_body(std::size_t max_line) {
  return error_body("request longer than " + std::to_string(max_line) + " bytes: discarded");
}

Json sdo_upload_body(canopen::DataType type, std::span<const std::uint8_t> data) {
  Json body = {{"ok", true}, {"hex", canopen::hex_bytes(data)}};
  try {
    body["value"] = type == canopen::DataType::kDomain ? canopen::hex_bytes(data) : canopen::format_value(type, data);
  } catch (const std::exception& e) {
    body = {{"ok", false}, {"error", e.what()}, {"hex", canopen::hex_bytes(data)}};
  }
  return body;
}

Json sdo_abort_body(std::error_code abort, bool by_server) {
  const std::string code = canopen::hex32(static_cast<std::uint32_t>(abort.value()));
  return {{"ok", false},
          {"error", "SDO abort " + code + ": " + abort.message()},
          {"abort_code", code},
          {"by_server", by_server}};
}

Json planned_axis(const PlannedAxis& p) {
  const profiles::Timing& t = p.plan.profile.timing();
  Json a = {{"axis", p.name},
            {"profile", p.timing == "velocity" ? std::string("velocity")
                                               : std::string(profiles::to_string(p.plan.profile.kind()))},
            {"timing", p.timing},
            {"x1", t.x1},
            {"x2", t.x2},
            {"r2", t.r2},
            {"m", p.plan.profile.m()},
            {"theta_rad", p.plan.profile.theta()},
            {"start_rad", p.start_rad},
            {"target_rad", p.target_rad},
            {"predicted_copper_j", p.predicted.copper_j},
            {"predicted_electrical_j", p.predicted.electrical_j},
            {"objective", p.objective == profiles::Objective::kBattery ? "battery" : "copper"},
            {"predicted_battery_j", p.predicted.battery_j},
            {"predicted_peak_current_a", p.peak_current_a}};
  if (p.timing == "from-state") {
    a["start_velocity_rad_s"] = p.start_velocity_rad_s;
    a["start_acceleration_rad_s2"] = p.start_acceleration_rad_s2;
  }
  if (p.plan.notes != 0) a["note"] = p.plan.note();
  if (!p.looser_limits.empty()) a["looser_limits"] = p.looser_limits;
  if (p.drive_profile) {  // mode pp: what the drive's generator is given
    a["drive_profile"] = {{"profile_velocity", p.drive_profile->velocity},
                          {"profile_acceleration", p.drive_profile->acceleration},
                          {"profile_deceleration", p.drive_profile->deceleration},
                          {"duration_s", p.drive_profile->duration_s}};
    if (p.drive_profile->jerk > 0) a["drive_profile"]["profile_jerk"] = p.drive_profile->jerk;
    if (p.drive_profile->target) a["drive_profile"]["target_position"] = *p.drive_profile->target;
  }
  return a;
}

Json planned_axes(const PlannedMove& plan) {
  Json axes = Json::array();
  for (const PlannedAxis& p : plan.axes) axes.push_back(planned_axis(p));
  return axes;
}

std::vector<std::uint8_t> from_hex(const std::string& s) {
  if (s.size() % 2 != 0) throw std::invalid_argument("hex data must have an even number of digits");
  std::vector<std::uint8_t> out;
  out.reserve(s.size() / 2);
  for (std::size_t i = 0; i < s.size(); i += 2) {
    const std::string byte = s.substr(i, 2);
    if (byte.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos) {
      throw std::invalid_argument("'" + byte + "' is not hex");
    }
    out.push_back(static_cast<std::uint8_t>(std::stoul(byte, nullptr, 16)));
  }
  return out;
}

}  // namespace joule::daemon::protocol
