// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled: start-up (Startup, startup.hpp: on every bus at once, boot-up of every configured node,
// with NMT reset and one retry; drive setup over SDO; NMT start; each bus's cycle in one Machine and
// one real-time thread; enabling), then the worker loop
// (daemon.cpp: the cycle's events routed to the components, faults, lost and recovered nodes, the
// traces, systemd notification) and the control socket's requests (control_service.hpp, parsed
// by control_protocol.hpp), with the SDO routing (sdo_router.hpp) and what jouled writes down
// (records.hpp). SIGTERM ramps moving axes down, disables the drives and exits 0; SIGHUP reopens
// the logs.

#include <atomic>
#include <chrono>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/canopen/data_type.hpp"
#include "joule/canopen/kernel_sync.hpp"
#include "joule/canopen/master.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/axis_waiters.hpp"
#include "joule/daemon/brakes.hpp"
#include "joule/daemon/control_protocol.hpp"
#include "joule/daemon/control_server.hpp"
#include "joule/daemon/control_service.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/daemon/event_reporter.hpp"
#include "joule/daemon/homing_coordinator.hpp"
#include "joule/daemon/identification.hpp"
#include "joule/daemon/jouled_log.hpp"
#include "joule/daemon/journal.hpp"
#include "joule/daemon/lifecycle.hpp"
#include "joule/daemon/logs.hpp"
#include "joule/daemon/machine.hpp"
#include "joule/daemon/metrics.hpp"
#include "joule/daemon/move_log.hpp"
#include "joule/daemon/move_tracker.hpp"
#include "joule/daemon/notify.hpp"
#include "joule/daemon/planner.hpp"
#include "joule/daemon/reconfigurer.hpp"
#include "joule/daemon/records.hpp"
#include "joule/daemon/rt_thread.hpp"
#include "joule/daemon/sdo_jobs.hpp"
#include "joule/daemon/sdo_port.hpp"
#include "joule/daemon/sdo_router.hpp"
#include "joule/daemon/service_status.hpp"
#include "joule/daemon/simulation.hpp"
#include "joule/daemon/startup.hpp"
#include "joule/daemon/supply_log.hpp"
#include "joule/daemon/trace_writer.hpp"
#include "joule/daemon/watchers.hpp"
#include "joule/profiles/identify.hpp"

namespace joule::daemon {

class Daemon final : private BusPort {
 public:
  explicit Daemon(config::Config config);
  ~Daemon() override;
  // Runs until SIGTERM/SIGINT; the exit status. Start-up failures throw std::runtime_error.
  int run();

 private:
  using Clock = std::chrono::steady_clock;
  using Json = nlohmann::json;

  // The worker's components, each with the ports it talks through (after the machine: the cycle
  // is their command sink).
  void make_components();
  void loop();
  void handle_signals();
  void handle_events();
  void handle_event(const Event& e);
  void run_sdo_jobs();
  void drain_traces();
  void report_bus_health();
  // Each bus's status as of the machine's last status().
  std::vector<const Status*> bus_statuses() const;
  // A node that booted again: its setup on a thread of its own, with a socket of its own.
  void start_setup(std::size_t axis, std::shared_ptr<Reconfigurer::Job> job);
  // Every NMT command jouled sends, so that the bus's cycle can tell it from another master's.
  std::error_code send_nmt(std::size_t bus, canopen::NmtCommand command, unsigned node) override;
  // BusPort, for the control requests
  bool has_node(std::size_t bus, canopen::NodeId node) const override;
  void queue_sdo(std::size_t bus, ClientId client, const Json& id, const protocol::SdoRequest& request) override;
  void drop_client(ClientId client) override;
  // A reply to a control client, a news event to the watchers.
  void reply(ClientId client, const Json& id, const Json& body);
  void broadcast(const Json& event);

  config::Config config_;
  Records records_;  // the journal, moves.jsonl, the traces, the metrics and the cycle's news
  Lifecycle life_;   // the signals, the stop they start, what systemd hears
  std::unique_ptr<ControlServer> control_;
  Plant plant_;    // the buses, every bus's cycle, the real-time thread, what each drive's setup found
  SdoRouter sdo_;  // every bus's SDO jobs, their ends back to whoever asked
  std::unique_ptr<BrakeSequencer> brakes_;
  std::unique_ptr<HomingCoordinator> homing_;
  std::unique_ptr<MoveTracker> tracker_;
  std::unique_ptr<SupplyLog> supply_log_;
  std::unique_ptr<Identification> identification_;
  std::unique_ptr<Reconfigurer> reconfigurer_;
  std::unique_ptr<ControlService> control_service_;
};

}  // namespace joule::daemon
