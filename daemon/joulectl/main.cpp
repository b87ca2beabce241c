// SPDX-License-Identifier: Apache-2.0
// joulectl: commands jouled over its control socket (status, enable, disable, move, stop,
// fault-reset, energy, watch, nmt, sdo) and, with --iface, talks to the bus directly for
// commissioning and debugging (nmt, sdo read/write, scan, watch) without the daemon.

#include <CLI/CLI.hpp>

#include <unistd.h>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "client.hpp"
#include "direct.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/cli/cli.hpp"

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

// What `move` takes on the command line.
struct MoveArgs {
  std::vector<std::string> targets;
  std::vector<std::string> through;  // [SECONDS:]AXIS=POSITION[,AXIS=POSITION...]
  std::optional<double> to, by, duration, deadline, x1, x2, r2, vmax, amax, jmax;
  std::string profile, timing;
  bool auto_duration = false, wait = false, relative = false, replace = false, no_stagger = false;
};

// The command line: the options, and the subcommands by name.
struct Cli {
  CLI::App app{"joulectl: command jouled, or (--iface) talk CANopen on the bus directly."};
  joule::joulectl::DirectOptions o;
  joule::joulectl::ClientOptions c;
  unsigned timeout_ms = 1000;
  bool block = false, no_block = false;
  std::string bus_name;
  // direct and daemon: nmt, sdo, watch; direct only: scan
  CLI::App *nmt = nullptr, *read = nullptr, *write = nullptr, *scan = nullptr, *watch = nullptr;
  std::string nmt_cmd, nmt_node;
  unsigned node = 0;
  std::string index_s, sub_s, type, value;
  unsigned scan_ms = 200;
  std::optional<std::uint64_t> count;
  std::optional<double> seconds;
  unsigned watch_period = 200;
  // daemon only
  CLI::App *status = nullptr, *enable = nullptr, *disable = nullptr, *stop = nullptr, *reset = nullptr,
           *confirm = nullptr, *home = nullptr, *move = nullptr, *identify = nullptr, *energy = nullptr, *jog = nullptr;
  std::string jog_axis;
  double jog_velocity = 0.0;
  std::optional<unsigned> jog_timeout_ms;
  std::vector<std::string> axes;
  MoveArgs m;
  std::string identify_axis, write_file;
  double travel = 1.0;
  bool apply = false;
  unsigned last = 10;
};

void add_global_options(Cli& x) {
  x.app.require_subcommand(1);
  x.app.fallthrough();  // the global options (--block, --timeout, --iface, ...) also after a subcommand
  if (const char* s = std::getenv("JOULE_SOCKET")) x.c.socket = s;
  x.app.add_option("--iface,-i", x.o.iface, "direct mode on this CAN interface (can0, vcan0), without jouled");
  x.app.add_option("--socket,-s", x.c.socket, "jouled's control socket ($JOULE_SOCKET)")->capture_default_str();
  x.app.add_flag("--json", x.c.json, "print jouled's answers as JSON lines");
  x.app.add_flag("--wide", x.c.wide, "every column of status and energy (by default they fit in 100 columns)");
  x.app.add_option("--timeout", x.timeout_ms, "SDO timeout in ms");
  x.app.add_option("--retries", x.o.sdo.retries, "re-sends of an unanswered SDO request");
  x.app.add_flag("--block", x.block, "force SDO block transfer");
  x.app.add_flag("--no-block", x.no_block, "never use SDO block transfer");
  x.app.add_option("--bus,-b", x.bus_name,
                   "jouled's bus, by its name in buses: (nmt, sdo; needed when a node id is on two)");
}

// nmt, sdo read/write, scan and watch: with --iface on the bus itself, else through jouled.
void add_bus_commands(Cli& x) {
  x.nmt = x.app.add_subcommand("nmt", "NMT command: start|stop|preop|reset|reset-comm NODE|all");
  x.nmt->add_option("command", x.nmt_cmd)->required();
  x.nmt->add_option("node", x.nmt_node)->required();
  auto* sdo = x.app.add_subcommand("sdo", "SDO read/write");
  sdo->require_subcommand(1);
  x.read = sdo->add_subcommand("read", "sdo read NODE INDEX SUB [TYPE] [FILE]");
  x.read->add_option("node", x.node)->required();
  x.read->add_option("index", x.index_s)->required();
  x.read->add_option("sub", x.sub_s)->required();
  x.read->add_option("type", x.type, "u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  x.read->add_option("file", x.value, "for domain: where to write the bytes (default stdout)");
  x.write = sdo->add_subcommand("write", "sdo write NODE INDEX SUB TYPE VALUE (domain: VALUE is a file)");
  x.write->add_option("node", x.node)->required();
  x.write->add_option("index", x.index_s)->required();
  x.write->add_option("sub", x.sub_s)->required();
  x.write->add_option("type", x.type)->required();
  x.write->add_option("value", x.value)->required();
  x.scan = x.app.add_subcommand("scan", "nodes present, with 0x1000 and 0x1018");
  x.scan->add_option("--wait", x.scan_ms, "how long each node may take to answer, ms");
  x.watch = x.app.add_subcommand("watch", "jouled: streamed status and events; --iface: a decoded bus trace");
  x.watch->add_option("--count,-n", x.count, "stop after this many frames");
  x.watch->add_option("--seconds", x.seconds, "stop after this long");
  x.watch->add_option("--period-ms", x.watch_period, "jouled: status every this many ms");
}

void add_move(Cli& x) {
  x.move = x.app.add_subcommand("move", "jouled: move lift --to 1.57 --duration 2, or move lift=1.0 turn=-0.5 --auto");
  MoveArgs& m = x.m;
  x.move->add_option("targets", m.targets, "AXIS (with --to/--by) or AXIS=POSITION ...")->required();
  x.move->add_option("--to", m.to, "absolute target, rad");
  x.move->add_option("--by", m.by, "relative distance, rad");
  x.move->add_flag("--relative", m.relative, "AXIS=VALUE are distances");
  x.move->add_option("--duration", m.duration, "seconds")->check(joule::cli::positive("s"));
  x.move->add_flag("--auto", m.auto_duration, "the energy-optimal duration (the default without --duration)");
  x.move->add_option("--deadline", m.deadline, "with --auto: at most this long, s")->check(joule::cli::positive("s"));
  x.move->add_option("--profile", m.profile, "parabolic trapezoid quadratic-spline s-curve as-curve optimal");
  x.move->add_option("--timing", m.timing, "optimal or paper");
  x.move->add_option("--x1", m.x1, "explicit timing");
  x.move->add_option("--x2", m.x2, "explicit timing");
  x.move->add_option("--r2", m.r2, "explicit timing");
  x.move->add_option("--vmax", m.vmax, "tighten the velocity limit for this move, rad/s")
      ->check(joule::cli::positive("rad/s"));
  x.move->add_option("--amax", m.amax, "tighten the acceleration limit, rad/s^2")
      ->check(joule::cli::positive("rad/s^2"));
  x.move->add_option("--jmax", m.jmax, "tighten the jerk limit, rad/s^3")->check(joule::cli::positive("rad/s^3"));
  x.move->add_flag("--replace", m.replace, "retarget: take over a moving axis from where it is (optimal)");
  x.move->add_flag("--no-stagger", m.no_stagger, "axes on a dc bus with stagger start together for this move");
  x.move->add_option("--through", m.through,
                     "a waypoint before the targets, SECONDS:AXIS=POSITION[,AXIS=POSITION...] (the targets then at "
                     "--duration), or without SECONDS on all of them: the times chosen for the least copper within "
                     "--duration, or with --auto the duration too");
  x.move->add_flag("--wait", m.wait, "wait for the end and print the measured energy");
}

// The commands only jouled carries out.
void add_daemon_commands(Cli& x) {
  x.status = x.app.add_subcommand("status", "jouled: axes, states, positions, cycle statistics");
  x.enable = x.app.add_subcommand("enable", "jouled: enable axes (all without names)");
  x.disable = x.app.add_subcommand("disable", "jouled: ramp down and disable axes");
  x.stop = x.app.add_subcommand("stop", "jouled: decelerate within the limits and hold");
  x.reset = x.app.add_subcommand("fault-reset", "jouled: reset a fault and enable again");
  x.confirm = x.app.add_subcommand("confirm-position",
                                   "jouled: the position of axes that rebooted is right (incremental encoders)");
  x.home = x.app.add_subcommand("home", "jouled: home axes with their drives' homing method (CiA 402 mode 6)");
  for (auto* s : {x.enable, x.disable, x.stop, x.reset, x.confirm}) s->add_option("axes", x.axes, "axis names");
  x.home->add_option("axes", x.axes, "axis names")->required();
  add_move(x);
  x.identify = x.app.add_subcommand(
      "identify", "jouled: move AXIS out and back within --travel and fit its inertia, friction and load");
  x.identify->add_option("axis", x.identify_axis, "the axis")->required();
  x.identify->add_option("--travel", x.travel, "rad each way from where it stands (axis side)")->capture_default_str();
  x.identify->add_flag("--apply", x.apply, "replace the axis's model in jouled when the fit is determined");
  x.identify->add_option("--write", x.write_file, "write the axis's motor: YAML fragment to this file");
  x.jog = x.app.add_subcommand("jog", "jouled: turn AXIS at VELOCITY rad/s until the timeout (a velocity command)");
  x.jog->add_option("axis", x.jog_axis, "the axis")->required();
  x.jog->add_option("velocity", x.jog_velocity, "rad/s at the axis (0 ramps to rest)")->required();
  x.jog->add_option("--timeout-ms", x.jog_timeout_ms, "ramp to rest this long after it (default: the axis's)")
      ->check(CLI::Range(1U, 60000U));
  x.energy = x.app.add_subcommand("energy", "jouled: the last moves' predicted and measured energy");
  x.energy->add_option("--last", x.last, "how many moves");
}

using Json = nlohmann::json;

// AXIS=POSITION ... into targets.
Json targets_of(const std::vector<std::string>& targets) {
  Json t = Json::object();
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
    if (end == 0 || end != a.size() - eq - 1) throw std::invalid_argument("'" + a + "': the position is not a number");
    t[a.substr(0, eq)] = v;
  }
  return t;
}

Json move_request(const MoveArgs& m) {
  Json r = {{"cmd", "move"}, {"wait", m.wait}};
  if (m.to && m.by) throw std::invalid_argument("--to and --by exclude each other");
  if (m.to || m.by) {
    if (m.targets.size() != 1 || m.targets[0].find('=') != std::string::npos)
      throw std::invalid_argument("--to/--by take one axis name");
    r["targets"] = Json{{m.targets[0], m.to ? *m.to : *m.by}};
    r["relative"] = m.by.has_value();
  } else {
    r["targets"] = targets_of(m.targets);
    r["relative"] = m.relative;
  }
  if (m.duration && m.auto_duration) throw std::invalid_argument("--duration and --auto exclude each other");
  r["duration"] = m.duration ? Json(*m.duration) : Json("auto");
  if (!m.through.empty()) {
    // The waypoints, then the targets as the last one, at the duration when the others have times.
    Json w = Json::array();
    bool timed = false;
    for (const std::string& p : m.through) {
      const auto colon = p.find(':');
      Json point = Json::object();
      if (colon != std::string::npos) {
        std::size_t end = 0;
        double at = 0;
        try {
          at = std::stod(p.substr(0, colon), &end);
        } catch (const std::logic_error&) {
          end = 0;
        }
        if (end == 0 || end != colon) throw std::invalid_argument("--through '" + p + "': the time is not a number");
        point["at_s"] = at;
        timed = true;
      }
      std::vector<std::string> pairs;
      std::string rest = colon == std::string::npos ? p : p.substr(colon + 1);
      for (std::size_t comma; (comma = rest.find(',')) != std::string::npos; rest.erase(0, comma + 1))
        pairs.push_back(rest.substr(0, comma));
      pairs.push_back(rest);
      point["targets"] = targets_of(pairs);
      w.push_back(point);
    }
    Json last = {{"targets", r["targets"]}};
    if (timed) {
      if (!m.duration) throw std::invalid_argument("--through with times needs --duration (the targets' time)");
      last["at_s"] = *m.duration;
      r.erase("duration");
    }
    w.push_back(last);
    r.erase("targets");
    r["waypoints"] = w;
  }
  if (m.deadline) r["deadline"] = *m.deadline;
  if (m.replace) r["replace"] = true;
  if (m.no_stagger) r["stagger"] = false;
  if (!m.profile.empty()) r["profile"] = m.profile;
  if (m.x1 || m.x2 || m.r2) {
    Json tm = Json::object();
    if (m.x1) tm["x1"] = *m.x1;
    if (m.x2) tm["x2"] = *m.x2;
    if (m.r2) tm["r2"] = *m.r2;
    r["timing"] = tm;
  } else if (!m.timing.empty()) {
    r["timing"] = m.timing;
  }
  Json l = Json::object();
  if (m.vmax) l["velocity"] = *m.vmax;
  if (m.amax) l["acceleration"] = *m.amax;
  if (m.jmax) l["jerk"] = *m.jmax;
  if (!l.empty()) r["limits"] = l;
  return r;
}

// Through jouled's control socket.
int run_daemon(Cli& x) {
  namespace ctl = joule::joulectl;
  Json axes = Json::array();
  for (const auto& n : x.axes) axes.push_back(n);
  const std::pair<CLI::App*, const char*> on_axes[] = {
      {x.enable, "enable"},     {x.disable, "disable"},          {x.stop, "stop"},
      {x.reset, "fault-reset"}, {x.confirm, "confirm-position"}, {x.home, "home"}};
  if (x.status->parsed()) return ctl::request(x.c, {{"cmd", "status"}});
  for (const auto& [sub, cmd] : on_axes) {
    if (sub->parsed()) return ctl::request(x.c, {{"cmd", cmd}, {"axes", axes}});
  }
  if (x.energy->parsed()) return ctl::request(x.c, {{"cmd", "energy"}, {"last", x.last}});
  if (x.identify->parsed()) {
    x.c.write_file = x.write_file;
    return ctl::request(
        x.c,
        {{"cmd", "identify"}, {"axis", x.identify_axis}, {"travel_rad", x.travel}, {"apply", x.apply}, {"wait", true}});
  }
  if (x.watch->parsed()) {
    x.c.redraw = !x.c.json && ::isatty(STDOUT_FILENO) == 1;  // piped: plain lines
    return ctl::request(x.c, {{"cmd", "watch"}, {"period_ms", x.watch_period}}, true, x.count, x.seconds);
  }
  if (x.move->parsed()) return ctl::request(x.c, move_request(x.m));
  if (x.jog->parsed()) {
    Json r = {{"cmd", "velocity"}, {"velocities", {{x.jog_axis, x.jog_velocity}}}};
    if (x.jog_timeout_ms) r["timeout_ms"] = *x.jog_timeout_ms;
    return ctl::request(x.c, r);
  }
  if (x.nmt->parsed()) {
    const Json target = x.nmt_node == "all" ? Json("all") : Json(x.nmt_node);
    Json r = {{"cmd", "nmt"}, {"command", x.nmt_cmd}, {"node", target}};
    if (!x.bus_name.empty()) r["bus"] = x.bus_name;
    return ctl::request(x.c, r);
  }
  if (x.read->parsed() || x.write->parsed()) {
    Json r = {
        {"cmd", x.read->parsed() ? "sdo-read" : "sdo-write"}, {"node", x.node}, {"index", x.index_s}, {"sub", x.sub_s}};
    if (!x.type.empty()) r["type"] = x.type;
    if (x.write->parsed()) r["value"] = x.value;
    if (!x.bus_name.empty()) r["bus"] = x.bus_name;
    return ctl::request(x.c, r);
  }
  if (x.scan->parsed()) throw std::invalid_argument("scan talks to the bus: give --iface");
  return 2;
}

// On the bus itself (--iface), without jouled.
int run_direct(Cli& x) {
  namespace ctl = joule::joulectl;
  for (auto* s : {x.status, x.enable, x.disable, x.stop, x.reset, x.move, x.energy, x.identify, x.home, x.jog}) {
    if (s->parsed()) throw std::invalid_argument(s->get_name() + " is a jouled command: leave out --iface");
  }
  joule::canopen::SocketCanBus bus(x.o.iface);
  if (x.nmt->parsed()) return ctl::nmt(bus, x.nmt_cmd, x.nmt_node);
  if (x.read->parsed() || x.write->parsed()) {
    const std::uint16_t index = parse_u16(x.index_s, "index");
    const std::uint16_t sub = parse_u16(x.sub_s, "sub-index");
    if (sub > 0xFF) throw std::invalid_argument("sub-index '" + x.sub_s + "' is not 0..0xFF");
    if (x.read->parsed())
      return ctl::sdo_read(bus, x.o, x.node, index, static_cast<std::uint8_t>(sub), x.type, x.value);
    return ctl::sdo_write(bus, x.o, x.node, index, static_cast<std::uint8_t>(sub), x.type, x.value);
  }
  if (x.scan->parsed()) return ctl::scan(bus, x.o, std::chrono::milliseconds{x.scan_ms});
  if (x.watch->parsed()) return ctl::watch(bus, x.count, x.seconds);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  Cli x;
  add_global_options(x);
  add_bus_commands(x);
  add_daemon_commands(x);
  joule::cli::add_version(x.app, "joulectl");
  if (const auto status = joule::cli::parse(x.app, argc, argv, "joulectl")) return *status;
  x.o.sdo.timeout = std::chrono::milliseconds{x.timeout_ms};
  if (x.block && x.no_block) {
    std::fprintf(stderr, "joulectl: --block and --no-block exclude each other\n");
    return 2;
  }
  x.o.mode = x.block      ? joule::canopen::SdoMode::kBlock
             : x.no_block ? joule::canopen::SdoMode::kSegmented
                          : joule::canopen::SdoMode::kAuto;
  try {
    return x.o.iface.empty() ? run_daemon(x) : run_direct(x);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "joulectl: %s\n", e.what());
    return 1;
  }
}
