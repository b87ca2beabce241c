// SPDX-License-Identifier: Apache-2.0
// joule-vdrive: virtual CiA 402 servo drives on a SocketCAN interface, for tests, the demo and
// debugging with candump/cansend. Each --node is a full CANopen slave with motor physics.
//   joule-vdrive --iface vcan0 --node 2 --node 3 [--energy-file FILE]
// SIGUSR1 writes the true energy of every drive to the energy file (one JSON object per line);
// SIGINT/SIGTERM write it and exit 0.

#include <CLI/CLI.hpp>

#include <algorithm>
#include <array>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <span>
#include <vector>

#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/cli/cli.hpp"
#include "joule/vdrive/config.hpp"
#include "joule/vdrive/virtual_drive.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;
volatile std::sig_atomic_t g_dump = 0;

void on_signal(int s) {
  if (s == SIGUSR1) {
    g_dump = 1;
  } else {
    g_stop = 1;
  }
}

bool write_energy(const std::string& path, const std::vector<std::unique_ptr<joule::vdrive::VirtualDrive>>& drives) {
  if (path.empty()) return true;
  std::ofstream out(path, std::ios::trunc);
  for (const auto& d : drives) out << d->energy_report() << '\n';
  out.flush();
  return static_cast<bool>(out);
}

// The command line.
struct Options {
  std::string iface = "vcan0", energy_file, eds_out, config_file, dc_link;
  bool brake_resistor = false;
  std::vector<unsigned> nodes;
  joule::vdrive::VirtualDriveConfig base;
  unsigned heartbeat_ms = 0;
  bool no_heartbeat = false, silent = false, sync_stepped = false;
  unsigned sdo_delay_ms = 0, ignore_rpdos = 0, raise_fault = 0;
  double negative_limit = 0, positive_limit = 0, home_switch = 0;
  CLI::Option *node_opt = nullptr, *neg_opt = nullptr, *pos_opt = nullptr, *home_opt = nullptr;
};

void add_fault_options(CLI::App& app, Options& o) {
  app.add_flag("--no-heartbeat", o.no_heartbeat, "fault injection: the drives never send heartbeats");
  app.add_flag("--silent", o.silent, "fault injection: the drives fall silent after their boot-up, like crashed nodes");
  app.add_option("--sdo-delay-ms", o.sdo_delay_ms, "fault injection: delay every SDO answer");
  app.add_option("--ignore-rpdos", o.ignore_rpdos, "fault injection: drop RPDOs for the first N SYNC cycles");
  app.add_option("--raise-fault", o.raise_fault, "fault injection: start in fault with this EMCY code (e.g. 0x2310)");
}

void add_machine_options(CLI::App& app, Options& o) {
  joule::vdrive::VirtualDriveConfig& base = o.base;
  app.add_option("--inertia", base.motor.inertia_kg_m2, "rotor plus load inertia, kg m^2");
  app.add_option("--resistance", base.motor.resistance_ohm, "winding resistance, ohm");
  app.add_option("--torque-constant", base.motor.torque_constant_nm_a, "N m/A");
  app.add_option("--viscous", base.motor.viscous_nm_s_rad, "N m s/rad");
  app.add_option("--coulomb", base.motor.coulomb_nm, "dry friction, N m");
  app.add_option("--load", base.motor.load_nm, "constant load torque, N m");
  app.add_option("--current-limit", base.motor.current_limit_a, "A");
  app.add_option("--encoder", base.increments_per_revolution, "increments per motor revolution");
  app.add_option("--eds", base.eds,
                 "be the drive this EDS describes: its objects, identity, modes and PDO mappings (const: fixed)")
      ->check(CLI::ExistingFile);
  o.neg_opt = app.add_option("--negative-limit", o.negative_limit,
                             "negative limit switch (0x60FD bit 0) at this motor position, rad from power-on");
  o.pos_opt = app.add_option("--positive-limit", o.positive_limit,
                             "positive limit switch (0x60FD bit 1) at this motor position, rad from power-on");
  o.home_opt = app.add_option("--home-switch", o.home_switch,
                              "home switch (0x60FD bit 2, active above it) at this motor position, rad");
  app.add_option("--index-phase", base.switches.index_phase_rad,
                 "where the encoder's index pulse lies in each motor revolution, rad");
}

void add_options(CLI::App& app, Options& o) {
  app.add_option("--config", o.config_file, "YAML file with one entry per drive (instead of --node)");
  add_fault_options(app, o);
  app.add_option("--write-eds", o.eds_out, "write the drive's EDS to FILE and exit");
  app.add_option("--iface,-i", o.iface, "CAN interface");
  o.node_opt = app.add_option("--node,-n", o.nodes, "node id of a drive (repeat for several)");
  app.add_option("--dc-link", o.dc_link,
                 "the --node drives share one supply of this name (its truth in 0x2006); in --config: dc_link");
  app.add_flag("--brake-resistor", o.brake_resistor, "with --dc-link: braking power the drives do not share is burnt");
  app.add_option("--energy-file", o.energy_file, "where SIGUSR1 and exit write the true energy (JSON lines)");
  app.add_option("--heartbeat-ms", o.heartbeat_ms,
                 "power-on producer heartbeat time 0x1017, kept by a reset node (0: off, as the standard's default)")
      ->check(CLI::Range(0, 65535));
  add_machine_options(app, o);
  // The physics runs on the drive's own clock, as a real drive's does. --sync-stepped steps it by
  // 0x60C2 per SYNC instead: deterministic, for a master whose setpoints come late (user-mode-linux).
  o.base.real_time = true;
  app.add_flag("--real-time", o.base.real_time, "run the physics on the drive's own clock (the default)");
  app.add_flag("--sync-stepped", o.sync_stepped,
               "step the physics by one interpolation period (0x60C2) per SYNC instead: deterministic, for a master "
               "that cannot keep time (user-mode-linux)");
}

int write_eds_file(const joule::vdrive::VirtualDriveConfig& base, const std::string& path) {
  joule::canopen::LoopbackNetwork net;
  auto bus = net.connect();
  joule::vdrive::VirtualDrive drive(*bus, base);
  std::ofstream out(path);
  joule::canopen::slave::write_eds(out, drive.dictionary(), "joule-vdrive", "joule");
  if (!out.flush()) {
    std::fprintf(stderr, "joule-vdrive: cannot write %s\n", path.c_str());
    return 1;
  }
  return 0;
}

// Fault injection from the command line goes through the same objects as over SDO.
void inject_faults(joule::canopen::slave::Dictionary& od, const Options& o) {
  auto le = [](unsigned v, std::size_t n) {
    std::array<std::uint8_t, 4> b{};
    for (std::size_t i = 0; i < n; ++i) b[i] = static_cast<std::uint8_t>(v >> (8 * i));
    return b;
  };
  const std::uint8_t off = 0, on = 1;
  if (o.no_heartbeat) od.write(0x2100, 1, std::span(&off, 1));
  if (o.silent) od.write(0x2100, 2, std::span(&on, 1));
  const auto rpdos = le(o.ignore_rpdos, 4), fault = le(o.raise_fault, 2), delay = le(o.sdo_delay_ms, 2);
  if (o.ignore_rpdos > 0) od.write(0x2100, 4, rpdos);
  if (o.raise_fault > 0) od.write(0x2100, 3, std::span(fault).first(2));
  if (o.sdo_delay_ms > 0) od.write(0x2100, 5, std::span(delay).first(2));
}

// The drives of --config and --node, booted, with the faults injected.
std::vector<std::unique_ptr<joule::vdrive::VirtualDrive>> start_drives(joule::canopen::Bus& bus, const Options& o) {
  std::vector<joule::vdrive::DriveEntry> entries;
  if (!o.config_file.empty()) entries = joule::vdrive::load_config(o.config_file);
  std::shared_ptr<joule::vdrive::DcLink> link;
  if (!o.dc_link.empty()) {
    link = joule::vdrive::DcLink::named(o.dc_link);
    link->set_brake_resistor(o.brake_resistor);
  } else if (o.brake_resistor) {
    throw std::invalid_argument("--brake-resistor needs --dc-link NAME (the supply it is on)");
  }
  for (unsigned n : o.nodes) {
    if (!joule::canopen::valid_node_id(n))
      throw std::invalid_argument("node " + std::to_string(n) + " is outside 1..127");
    joule::vdrive::DriveEntry e{o.base, o.heartbeat_ms};
    e.config.node = static_cast<joule::canopen::NodeId>(n);
    e.config.serial = n;
    e.config.dc_link = link;
    entries.push_back(e);
  }
  std::vector<std::unique_ptr<joule::vdrive::VirtualDrive>> drives;
  for (auto& e : entries) {
    e.config.real_time = o.base.real_time;
    e.config.heartbeat_ms = static_cast<std::uint16_t>(std::min(e.heartbeat_ms, 0xFFFFU));
    drives.push_back(std::make_unique<joule::vdrive::VirtualDrive>(bus, e.config));
  }
  const auto start = std::chrono::steady_clock::now();
  for (auto& d : drives) {
    d->boot(start);
    inject_faults(d->dictionary(), o);
  }
  return drives;
}

// Until SIGINT or SIGTERM: the bus's frames to every drive, their clocks, the energy file on SIGUSR1.
int run(joule::canopen::SocketCanBus& bus, std::vector<std::unique_ptr<joule::vdrive::VirtualDrive>>& drives,
        const std::string& energy_file) {
  joule::canopen::ReceivedFrame r;
  std::error_code ec;
  // The loop wakes at least every millisecond; a gap longer than this one is the host not
  // running the emulator (a loaded machine, a paused virtual machine), never the bus.
  constexpr std::chrono::milliseconds kStall{100};
  auto last = std::chrono::steady_clock::now();
  while (!g_stop) {
    bus.wait(std::chrono::milliseconds{1}, ec);
    const auto woke = std::chrono::steady_clock::now();
    while (bus.receive(r, ec)) {
      const auto now = std::chrono::steady_clock::now();
      for (auto& d : drives) d->on_frame(r.frame, now);
    }
    const auto now = std::chrono::steady_clock::now();
    if (woke - last > kStall) {
      for (auto& d : drives) d->resumed_after_stall(last, now);
    }
    last = now;
    for (auto& d : drives) d->poll(now);
    if (g_dump) {
      g_dump = 0;
      if (!write_energy(energy_file, drives))
        std::fprintf(stderr, "joule-vdrive: cannot write %s\n", energy_file.c_str());
    }
  }
  if (!write_energy(energy_file, drives)) {
    std::fprintf(stderr, "joule-vdrive: cannot write %s\n", energy_file.c_str());
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"joule-vdrive: virtual CiA 402 servo drives with motor physics on SocketCAN"};
  Options o;
  add_options(app, o);
  joule::cli::add_version(app, "joule-vdrive");
  if (const auto status = joule::cli::parse(app, argc, argv, "joule-vdrive")) return *status;
  if (o.sync_stepped) o.base.real_time = false;
  if (o.neg_opt->count() > 0) o.base.switches.negative_limit_rad = o.negative_limit;
  if (o.pos_opt->count() > 0) o.base.switches.positive_limit_rad = o.positive_limit;
  if (o.home_opt->count() > 0) o.base.switches.home_switch_rad = o.home_switch;
  if (!o.eds_out.empty()) return write_eds_file(o.base, o.eds_out);
  if (o.node_opt->count() == 0 && o.config_file.empty()) {
    std::fprintf(stderr, "joule-vdrive: give at least one --node, or --config FILE\n");
    return 2;
  }
  if (o.base.motor.current_limit_a > 1e8) o.base.motor.current_limit_a = 3.0 * o.base.rated_current_a;

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGUSR1, on_signal);
  try {
    // A deep receive queue: what came while the host did not run the emulator is still heard
    // (a real drive's controller takes every frame as it comes).
    joule::canopen::SocketCanOptions bus_options;
    bus_options.receive_buffer_bytes = 8 << 20;
    joule::canopen::SocketCanBus bus(o.iface, bus_options);
    auto drives = start_drives(bus, o);
    std::fprintf(stderr, "joule-vdrive: %zu drive(s) on %s\n", drives.size(), o.iface.c_str());
    return run(bus, drives, o.energy_file);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "joule-vdrive: %s\n", e.what());
    return 1;
  }
}
