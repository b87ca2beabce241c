// joulectl: commands jouled over its control socket (status, enable, disable, move, stop,
// fault-reset, energy, watch, nmt, sdo) and, with --iface, talks to the bus directly for
// commissioning and debugging (nmt, sdo read/write, scan, watch) without the daemon.

#include <CLI/CLI.hpp>

#include <cstdio>
#include <cstdlib>
#include <memory>

#include "client.hpp"
#include "direct.hpp"
#include "joule/canopen/socketcan_bus.hpp"

namespace {

std::uint16_t parse_u16(const std::string& s, const char* what) {
  std::size_t end = 0;
  unsigned long v = 0;
  try {
    v = std::stoul(s, &end, 0);
  } catch (const std::logic_error&) {
    end = 0;
  }
  if (end != s.size() || v > 0xFFFF) throw std::invalid_argument(std::string(what) + " '" + s + "' is not 0..0xFFFF");
  return static_cast<std::uint16_t>(v);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"joulectl: command jouled, or (--iface) talk CANopen on the bus directly."};
  app.require_subcommand(1);
  app.fallthrough();  // the global options (--block, --timeout, --iface, ...) also after a subcommand
  joule::joulectl::DirectOptions o;
  joule::joulectl::ClientOptions c;
  if (const char* s = std::getenv("JOULE_SOCKET")) c.socket = s;
  unsigned timeout_ms = 1000;
  bool block = false, no_block = false;
  app.add_option("--iface,-i", o.iface, "direct mode on this CAN interface (can0, vcan0), without jouled");
  app.add_option("--socket,-s", c.socket, "jouled's control socket ($JOULE_SOCKET)")->capture_default_str();
  app.add_flag("--json", c.json, "print jouled's answers as JSON lines");
  app.add_option("--timeout", timeout_ms, "SDO timeout in ms");
  app.add_option("--retries", o.sdo.retries, "re-sends of an unanswered SDO request");
  app.add_flag("--block", block, "force SDO block transfer");
  app.add_flag("--no-block", no_block, "never use SDO block transfer");
  std::string bus_name;
  app.add_option("--bus,-b", bus_name,
                 "jouled's bus, by its name in buses: (nmt, sdo; needed when a node id is on two)");

  auto* nmt = app.add_subcommand("nmt", "NMT command: start|stop|preop|reset|reset-comm NODE|all");
  std::string nmt_cmd, nmt_node;
  nmt->add_option("command", nmt_cmd)->required();
  nmt->add_option("node", nmt_node)->required();

  auto* sdo = app.add_subcommand("sdo", "SDO read/write");
  sdo->require_subcommand(1);
  unsigned node = 0;
  std::string index_s, sub_s, type, value;
  auto* read = sdo->add_subcommand("read", "sdo read NODE INDEX SUB [TYPE] [FILE]");
  read->add_option("node", node)->required();
  read->add_option("index", index_s)->required();
  read->add_option("sub", sub_s)->required();
  read->add_option("type", type, "u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  read->add_option("file", value, "for domain: where to write the bytes (default stdout)");
  auto* write = sdo->add_subcommand("write", "sdo write NODE INDEX SUB TYPE VALUE (domain: VALUE is a file)");
  write->add_option("node", node)->required();
  write->add_option("index", index_s)->required();
  write->add_option("sub", sub_s)->required();
  write->add_option("type", type)->required();
  write->add_option("value", value)->required();

  auto* scan = app.add_subcommand("scan", "nodes present, with 0x1000 and 0x1018");
  unsigned scan_ms = 200;
  scan->add_option("--wait", scan_ms, "how long each node may take to answer, ms");

  auto* watch = app.add_subcommand("watch", "jouled: streamed status and events; --iface: a decoded bus trace");
  std::optional<std::uint64_t> count;
  std::optional<double> seconds;
  watch->add_option("--count,-n", count, "stop after this many frames");
  watch->add_option("--seconds", seconds, "stop after this long");
  unsigned watch_period = 200;
  watch->add_option("--period-ms", watch_period, "jouled: status every this many ms");

  // --- daemon mode
  auto* status = app.add_subcommand("status", "jouled: axes, states, positions, cycle statistics");
  std::vector<std::string> axes;
  auto* enable = app.add_subcommand("enable", "jouled: enable axes (all without names)");
  auto* disable = app.add_subcommand("disable", "jouled: ramp down and disable axes");
  auto* stop = app.add_subcommand("stop", "jouled: decelerate within the limits and hold");
  auto* reset = app.add_subcommand("fault-reset", "jouled: reset a fault and enable again");
  auto* confirm = app.add_subcommand("confirm-position",
                                     "jouled: the position of axes that rebooted is right (incremental encoders)");
  auto* home = app.add_subcommand("home", "jouled: home axes with their drives' homing method (CiA 402 mode 6)");
  for (auto* s : {enable, disable, stop, reset, confirm}) s->add_option("axes", axes, "axis names");
  home->add_option("axes", axes, "axis names")->required();
  auto* move =
      app.add_subcommand("move", "jouled: move lift --to 1.57 --duration 2, or move lift=1.0 turn=-0.5 --auto");
  std::vector<std::string> targets;
  std::optional<double> to, by, duration, deadline, x1, x2, r2, vmax, amax, jmax;
  std::string profile, timing;
  bool auto_duration = false, wait = false, relative = false;
  move->add_option("targets", targets, "AXIS (with --to/--by) or AXIS=POSITION ...")->required();
  move->add_option("--to", to, "absolute target, rad");
  move->add_option("--by", by, "relative distance, rad");
  move->add_flag("--relative", relative, "AXIS=VALUE are distances");
  move->add_option("--duration", duration, "seconds");
  move->add_flag("--auto", auto_duration, "the energy-optimal duration (the default without --duration)");
  move->add_option("--deadline", deadline, "with --auto: at most this long, s");
  move->add_option("--profile", profile, "parabolic trapezoid quadratic-spline s-curve as-curve optimal");
  move->add_option("--timing", timing, "optimal or paper");
  move->add_option("--x1", x1, "explicit timing");
  move->add_option("--x2", x2, "explicit timing");
  move->add_option("--r2", r2, "explicit timing");
  move->add_option("--vmax", vmax, "tighten the velocity limit for this move, rad/s");
  move->add_option("--amax", amax, "tighten the acceleration limit, rad/s^2");
  move->add_option("--jmax", jmax, "tighten the jerk limit, rad/s^3");
  move->add_flag("--wait", wait, "wait for the end and print the measured energy");
  auto* identify = app.add_subcommand(
      "identify", "jouled: move AXIS out and back within --travel and fit its inertia, friction and load");
  std::string identify_axis, write_file;
  double travel = 1.0;
  bool apply = false;
  identify->add_option("axis", identify_axis, "the axis")->required();
  identify->add_option("--travel", travel, "rad each way from where it stands (axis side)")->capture_default_str();
  identify->add_flag("--apply", apply, "replace the axis's model in jouled when the fit is determined");
  identify->add_option("--write", write_file, "write the axis's motor: YAML fragment to this file");
  auto* energy = app.add_subcommand("energy", "jouled: the last moves' predicted and measured energy");
  unsigned last = 10;
  energy->add_option("--last", last, "how many moves");

  CLI11_PARSE(app, argc, argv);
  o.sdo.timeout = std::chrono::milliseconds{timeout_ms};
  if (block && no_block) {
    std::fprintf(stderr, "joulectl: --block and --no-block exclude each other\n");
    return 2;
  }
  o.mode = block      ? joule::canopen::SdoMode::kBlock
           : no_block ? joule::canopen::SdoMode::kSegmented
                      : joule::canopen::SdoMode::kAuto;

  try {
    using Json = nlohmann::json;
    auto axes_json = [&] {
      Json a = Json::array();
      for (const auto& n : axes) a.push_back(n);
      return a;
    };
    if (o.iface.empty()) {
      if (status->parsed()) return joule::joulectl::request(c, {{"cmd", "status"}});
      if (enable->parsed()) return joule::joulectl::request(c, {{"cmd", "enable"}, {"axes", axes_json()}});
      if (disable->parsed()) return joule::joulectl::request(c, {{"cmd", "disable"}, {"axes", axes_json()}});
      if (stop->parsed()) return joule::joulectl::request(c, {{"cmd", "stop"}, {"axes", axes_json()}});
      if (reset->parsed()) return joule::joulectl::request(c, {{"cmd", "fault-reset"}, {"axes", axes_json()}});
      if (confirm->parsed()) return joule::joulectl::request(c, {{"cmd", "confirm-position"}, {"axes", axes_json()}});
      if (home->parsed()) return joule::joulectl::request(c, {{"cmd", "home"}, {"axes", axes_json()}});
      if (energy->parsed()) return joule::joulectl::request(c, {{"cmd", "energy"}, {"last", last}});
      if (identify->parsed()) {
        c.write_file = write_file;
        return joule::joulectl::request(
            c,
            {{"cmd", "identify"}, {"axis", identify_axis}, {"travel_rad", travel}, {"apply", apply}, {"wait", true}});
      }
      if (watch->parsed()) {
        return joule::joulectl::request(c, {{"cmd", "watch"}, {"period_ms", watch_period}}, true, count, seconds);
      }
      if (move->parsed()) {
        Json r = {{"cmd", "move"}, {"wait", wait}};
        Json t = Json::object();
        if (to && by) throw std::invalid_argument("--to and --by exclude each other");
        if (to || by) {
          if (targets.size() != 1 || targets[0].find('=') != std::string::npos)
            throw std::invalid_argument("--to/--by take one axis name");
          t[targets[0]] = to ? *to : *by;
          r["relative"] = by.has_value();
        } else {
          for (const auto& a : targets) {
            const auto eq = a.find('=');
            if (eq == std::string::npos || eq == 0)
              throw std::invalid_argument("'" + a + "': expected AXIS=POSITION, or one AXIS with --to");
            std::size_t end = 0;
            double v = 0;
            try {
              v = std::stod(a.substr(eq + 1), &end);
            } catch (const std::logic_error&) {
              end = 0;
            }
            if (end == 0 || end != a.size() - eq - 1)
              throw std::invalid_argument("'" + a + "': the position is not a number");
            t[a.substr(0, eq)] = v;
          }
          r["relative"] = relative;
        }
        r["targets"] = t;
        if (duration && auto_duration) throw std::invalid_argument("--duration and --auto exclude each other");
        r["duration"] = duration ? Json(*duration) : Json("auto");
        if (deadline) r["deadline"] = *deadline;
        if (!profile.empty()) r["profile"] = profile;
        if (x1 || x2 || r2) {
          Json tm = Json::object();
          if (x1) tm["x1"] = *x1;
          if (x2) tm["x2"] = *x2;
          if (r2) tm["r2"] = *r2;
          r["timing"] = tm;
        } else if (!timing.empty()) {
          r["timing"] = timing;
        }
        Json l = Json::object();
        if (vmax) l["velocity"] = *vmax;
        if (amax) l["acceleration"] = *amax;
        if (jmax) l["jerk"] = *jmax;
        if (!l.empty()) r["limits"] = l;
        return joule::joulectl::request(c, r);
      }
      if (nmt->parsed()) {
        const Json target = nmt_node == "all" ? Json("all") : Json(nmt_node);
        Json r = {{"cmd", "nmt"}, {"command", nmt_cmd}, {"node", target}};
        if (!bus_name.empty()) r["bus"] = bus_name;
        return joule::joulectl::request(c, r);
      }
      if (read->parsed() || write->parsed()) {
        Json r = {
            {"cmd", read->parsed() ? "sdo-read" : "sdo-write"}, {"node", node}, {"index", index_s}, {"sub", sub_s}};
        if (!type.empty()) r["type"] = type;
        if (write->parsed()) r["value"] = value;
        if (!bus_name.empty()) r["bus"] = bus_name;
        return joule::joulectl::request(c, r);
      }
      if (scan->parsed()) throw std::invalid_argument("scan talks to the bus: give --iface");
      return 2;
    }
    for (auto* s : {status, enable, disable, stop, reset, move, energy, identify, home}) {
      if (s->parsed()) throw std::invalid_argument(s->get_name() + " is a jouled command: leave out --iface");
    }
    joule::canopen::SocketCanBus bus(o.iface);
    if (nmt->parsed()) return joule::joulectl::nmt(bus, nmt_cmd, nmt_node);
    if (read->parsed() || write->parsed()) {
      const std::uint16_t index = parse_u16(index_s, "index");
      const std::uint16_t sub = parse_u16(sub_s, "sub-index");
      if (sub > 0xFF) throw std::invalid_argument("sub-index '" + sub_s + "' is not 0..0xFF");
      if (read->parsed())
        return joule::joulectl::sdo_read(bus, o, node, index, static_cast<std::uint8_t>(sub), type, value);
      return joule::joulectl::sdo_write(bus, o, node, index, static_cast<std::uint8_t>(sub), type, value);
    }
    if (scan->parsed()) return joule::joulectl::scan(bus, o, std::chrono::milliseconds{scan_ms});
    if (watch->parsed()) return joule::joulectl::watch(bus, count, seconds);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 1;
  }
  return 2;
}
