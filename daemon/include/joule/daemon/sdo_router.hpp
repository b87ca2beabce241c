// SPDX-License-Identifier: Apache-2.0
#pragma once
// The worker's SDO routing: one SDO job queue per bus (sdo_jobs.hpp), run on that bus's worker
// master, and every job's end sent back to whoever queued it: the brakes', the homing's or the PP trapezoids' SdoPort
// (each under a client id of its own) or the control client that asked. Worker thread only.

#include <chrono>
#include <cstddef>
#include <functional>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/canopen/master.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/control_protocol.hpp"
#include "joule/daemon/sdo_jobs.hpp"
#include "joule/daemon/sdo_port.hpp"

namespace joule::daemon {

class SdoRouter {
 public:
  using Clock = std::chrono::steady_clock;
  using MasterOf = std::function<canopen::Master&(std::size_t bus)>;
  using Busy = std::function<bool(std::size_t bus, canopen::NodeId node)>;
  using Reply = SdoJobQueue::Reply;
  static constexpr ClientId kBrakeClient = ~ClientId{0};
  static constexpr ClientId kHomingClient = ~ClientId{0} - 1;
  static constexpr ClientId kProfileClient = ~ClientId{0} - 2;  // mode pp: each move's trapezoid

  // `master_of(bus)`: the worker's master of each of config.buses.
  SdoRouter(const config::Config& config, MasterOf master_of);
  SdoRouter(const SdoRouter&) = delete;
  SdoRouter& operator=(const SdoRouter&) = delete;

  SdoPort& brakes() noexcept { return brakes_; }
  SdoPort& homing() noexcept { return homing_; }
  SdoPort& profiles() noexcept { return profiles_; }
  // A control client's transfer on `bus`. Throws std::runtime_error when the node's queue is full.
  void queue(std::size_t bus, ClientId client, const nlohmann::json& id, const protocol::SdoRequest& request);
  // A client that went away: its waiting jobs are dropped.
  void drop_client(ClientId client);
  // Every bus's queue: the transfers that ended are routed (a control client's answer to
  // `reply`), the next ones start; a node for which `busy` says so is left alone.
  void run(Clock::time_point now, const Busy& busy, const Reply& reply);
  std::size_t pending() const noexcept;

 private:
  // A component's port under `client`, on the queue of its axis's bus.
  SdoPort port(ClientId client);

  const config::Config& config_;
  MasterOf master_of_;
  std::vector<SdoJobQueue> queues_;  // per bus
  SdoPort brakes_, homing_, profiles_;
};

}  // namespace joule::daemon
