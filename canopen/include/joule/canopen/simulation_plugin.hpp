// SPDX-License-Identifier: Apache-2.0
#pragma once
// The interface of a simulation plugin: simulated CANopen nodes on an in-process loopback network,
// in a shared module that jouled loads at run time (bus.interface: sim), so that no production
// binary links the emulator. joule-vdrive's module (vdrive/sim) implements it.
//
// The module exports, with C linkage, a function of type CreateSimulation under the name
// kCreateSimulationSymbol. It parses `description` (joule-vdrive's YAML drive list), starts its
// nodes on `network` and returns an object whose destructor stops them, or nullptr with `error`
// set. Both sides are built from this tree with the same compiler (the module is installed
// beside jouled), so C++ types may cross.

#include <memory>
#include <string>

#include "joule/canopen/loopback_bus.hpp"

namespace joule::canopen {

class SimulatedNodes {
 public:
  SimulatedNodes() = default;
  SimulatedNodes(const SimulatedNodes&) = delete;
  SimulatedNodes& operator=(const SimulatedNodes&) = delete;
  virtual ~SimulatedNodes() = default;
  virtual std::string describe() const = 0;  // e.g. "2 joule-vdrive drives: nodes 2, 3"
};

using CreateSimulation = SimulatedNodes*(LoopbackNetwork& network, const std::string& description, std::string& error);
inline constexpr const char* kCreateSimulationSymbol = "joule_create_simulation";

}  // namespace joule::canopen
