// SPDX-License-Identifier: Apache-2.0
#pragma once
// The control socket's requests carried out: the protocol (control_protocol.hpp) has parsed and
// checked them; what needs jouled's state (is the node an axis, is jouled stopping, the cycle's
// command queue, a brake, a homing) is checked here, and each request goes to the component that
// does it. Answers and events go out through `send`; clients that wait or watch are kept here.
// Worker thread only.

#include <chrono>
#include <functional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/canopen/nmt.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/axis_waiters.hpp"
#include "joule/daemon/brakes.hpp"
#include "joule/daemon/control_protocol.hpp"
#include "joule/daemon/control_server.hpp"
#include "joule/daemon/homing_coordinator.hpp"
#include "joule/daemon/identification.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/move_tracker.hpp"
#include "joule/daemon/ports.hpp"
#include "joule/daemon/watchers.hpp"

namespace joule::daemon {

// The buses as the requests need them.
class BusPort {
 public:
  virtual ~BusPort() = default;
  virtual std::error_code send_nmt(std::size_t bus, canopen::NmtCommand command, unsigned node) = 0;
  virtual bool has_node(std::size_t bus, canopen::NodeId node) const = 0;
  // A client's SDO transfer, answered when it ends; throws when the node's queue is full.
  virtual void queue_sdo(std::size_t bus, ClientId client, const nlohmann::json& id,
                         const protocol::SdoRequest& request) = 0;
  // A client went away: its transfers not yet on the bus are dropped.
  virtual void drop_client(ClientId client) = 0;
};

class ControlService final : public ControlHandler {
 public:
  using Clock = std::chrono::steady_clock;
  using Json = nlohmann::json;
  struct Ports {
    CommandSink& cycle;
    StatusView& status;
    std::function<const Status&(std::size_t bus)> bus_status;  // each bus's own, as of the last status()
    BusPort& buses;
    BrakeSequencer& brakes;
    HomingCoordinator& homing;
    MoveTracker& moves;
    Identification& identification;
    const MoveLog& move_log;
    Logger& log;
    std::function<void(ClientId client, const std::string& line)> send;
    std::function<bool()> stopping;  // jouled stops: only what allowed_while_stopping says is taken
    std::function<bool()> realtime;  // the cycle runs SCHED_FIFO
    // The shared supplies (config dc_buses): their totals, and their last `n` busy periods' records.
    std::function<nlohmann::json()> dc_buses;
    std::function<nlohmann::json(std::size_t n)> dc_bus_records;
  };

  ControlService(const config::Config& config, Ports ports);

  void on_line(ClientId client, std::string_view line) override;
  void on_oversized(ClientId client) override;
  void on_close(ClientId client) override;

  void reply(ClientId client, const Json& id, const Json& body);
  // To every watcher.
  void broadcast(const Json& event) { watchers_.broadcast(event); }
  // Once a pass: the waiting clients answered, the watchers' status when due.
  void update(Clock::time_point now);
  Json status_json();

 private:
  // One per request type; `deferred` when the answer comes later (a wait, an SDO transfer).
  Json handle(ClientId client, const Json& id, const protocol::StatusRequest& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::MoveCommand& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::AxesCommand& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::ConfirmPosition& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::EnergyQuery& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::NmtRequest& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::SdoRequest& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::Watch& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::Unwatch& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::Identify& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::Home& r, bool& deferred);
  Json handle(ClientId client, const Json& id, const protocol::VelocityCommand& r, bool& deferred);
  Json bus_json(std::size_t bus, const Status& status) const;
  // The bus a client names (empty: the one bus, or the one that has the node); throws with the
  // choices when it is ambiguous or unknown.
  std::size_t bus_for(const std::string& name, std::optional<unsigned> node) const;

  const config::Config& config_;
  Ports ports_;
  std::vector<std::string> axis_names_;  // config_.axes' names, in order, for the protocol
  Watchers watchers_;
  AxisWaiters waiters_;
};

}  // namespace joule::daemon
