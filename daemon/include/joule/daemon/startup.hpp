// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's start-up, as a component of its own: on every bus at once, another master listened
// for, the boot-up of every configured node (NMT reset, one retry), each drive's setup over SDO,
// each bus's cycle and SYNC in one Machine and one real-time thread, NMT start, and enabling.
// What it builds is the Plant the worker then runs on. Setup code: it throws std::runtime_error
// with a message an operator can act on.

#include <functional>
#include <memory>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/kernel_sync.hpp"
#include "joule/canopen/master.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/control_service.hpp"
#include "joule/daemon/jouled_log.hpp"
#include "joule/daemon/machine.hpp"
#include "joule/daemon/notify.hpp"
#include "joule/daemon/reconfigurer.hpp"
#include "joule/daemon/rt_thread.hpp"
#include "joule/daemon/simulation.hpp"
#include "joule/drives/setup.hpp"

namespace joule::daemon {

// One CAN bus: its sockets, its worker's master (SDO), its SYNC and the clients' SDO jobs.
struct BusLink {
  std::unique_ptr<Simulation> simulation;  // interface: sim (before the sockets that use it)
  std::unique_ptr<canopen::Bus> rt;
  std::unique_ptr<canopen::Bus> worker_bus;
  std::unique_ptr<canopen::Bus> trace;
  std::unique_ptr<canopen::Master> worker;
  std::unique_ptr<canopen::KernelSync> kernel_sync;  // before the cycle: the RT thread uses it
  canopen::BusStats seen{};                          // the health last reported
};

// What the worker runs on: the buses, every bus's cycle (after the sockets they use), the
// real-time thread, and per axis what its drive's setup found.
struct Plant {
  std::vector<BusLink> buses;
  std::unique_ptr<Machine> machine;
  std::unique_ptr<RealtimeThread> rt;
  std::vector<Configured> drives;
};

// An endpoint on bus `bus`: a SocketCAN socket on its interface, or one on its simulated network.
std::unique_ptr<canopen::Bus> open_bus(const config::Config& config, const Plant& plant, std::size_t bus,
                                       bool realtime);
// What a drive's setup found, kept for the axis, its notes logged (at start-up, and for a node
// that booted again).
void apply_setup(const config::Config& config, JouledLog& log, Plant& plant, std::size_t axis,
                 const Configured& configured);

// Drive setup over SDO on `bus` (blocking): mapping, heartbeats, units, the notes to log. It
// touches nothing of the daemon's, so that a node that booted again is set up on its own thread.
// Throws std::runtime_error naming the axis.
Configured setup_axis(canopen::Bus& bus, const config::AxisConfig& axis, const config::BusConfig& bus_config);

// The axis's homing parameters in the drive's units (0x6098, 0x6099, 0x609A, 0x607C).
drives::HomingSetup homing_setup(const config::AxisConfig& axis);

// The cycle's view of an axis, from its configuration and what its setup found: the one place
// AxisSetup is filled.
AxisSetup axis_setup(const config::AxisConfig& axis, const drives::DriveUnits& units,
                     drives::CurrentFeedback current_feedback, bool quick_stop = true);
// The drive's quick stop deceleration (axis side, rad/s²): quick_stop.deceleration, else the
// axis's acceleration limit (0: neither, the drive's own is left).
double quick_stop_deceleration(const config::AxisConfig& axis) noexcept;

class Startup {
 public:
  // `nmt` sends jouled's NMT commands (so that the cycle can tell them from another master's);
  // `on_machine` runs once the machine exists, before the nodes are started.
  Startup(const config::Config& config, JouledLog& log, Notifier& notify, Plant& plant, BusPort& nmt,
          std::function<void()> on_machine);
  // The whole sequence, up to every axis enabled.
  void run();

 private:
  using Clock = std::chrono::steady_clock;
  void open_buses();
  // Before jouled sends anything: another master's SYNC, NMT, SDO requests or heartbeat on
  // the bus make it refuse to start.
  void listen_for_other_masters();
  void wait_for_boot();
  void start_cycle();  // every bus's cycle and SYNC, the workers' masters and the real-time thread
  void enable_all();

  const config::Config& config_;
  JouledLog& log_;
  Notifier& notify_;
  Plant& plant_;
  BusPort& nmt_;
  std::function<void()> on_machine_;
};

}  // namespace joule::daemon
