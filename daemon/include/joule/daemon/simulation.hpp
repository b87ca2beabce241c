// SPDX-License-Identifier: Apache-2.0
#pragma once
// bus.interface: sim. jouled runs its configured axes against simulated drives on an in-process
// loopback network: the same cycle, planner, energy log and control socket, on any Linux machine
// and without CAN, so that joule can be tried anywhere and the real-time cycle measured natively.
// The drives are joule-vdrive's, in a module loaded at run time (canopen/simulation_plugin.hpp):
// jouled itself links no emulator code. One drive per axis, with the axis's node, motor and
// encoder; they step their physics per SYNC.
//
// The module is found at $JOULE_SIM_MODULE, else beside the build tree's jouled, else where
// `cmake --install` put it.

#include <memory>
#include <string>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/simulation_plugin.hpp"
#include "joule/config/config.hpp"

namespace joule::daemon {

// The joule-vdrive YAML (drives: ...) for the axes on bus `bus`.
std::string simulated_drives(const config::Config& config, std::size_t bus = 0);

class Simulation {
 public:
  // Loads the module and starts the drives of bus `bus` (each simulated bus is a network of its
  // own); throws std::runtime_error saying what is missing.
  Simulation(const config::Config& config, std::size_t bus);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  std::unique_ptr<canopen::Bus> connect(const std::string& name);
  std::string describe() const;

 private:
  canopen::LoopbackNetwork network_;
  void* module_ = nullptr;
  std::string path_;
  std::unique_ptr<canopen::SimulatedNodes> nodes_;  // destroyed before the module is closed
};

}  // namespace joule::daemon
