#pragma once
// jouled: start-up (Startup, startup.hpp: on every bus at once, boot-up of every configured node,
// with NMT reset and one retry; drive setup over SDO; NMT start; each bus's cycle in one Machine and
// one real-time thread; enabling), then the worker loop
// (daemon.cpp: the cycle's events, faults, lost and recovered nodes, the traces, systemd
// notification) and the control socket's requests (daemon_control.cpp, parsed by
// control_protocol.hpp), with the SDO job queue (sdo_jobs.hpp) and the move records
// (move_log.hpp). SIGTERM ramps moving axes down, disables the drives and exits 0; SIGHUP reopens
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
#include "joule/daemon/rt_thread.hpp"
#include "joule/daemon/sdo_jobs.hpp"
#include "joule/daemon/sdo_port.hpp"
#include "joule/daemon/service_status.hpp"
#include "joule/daemon/simulation.hpp"
#include "joule/daemon/startup.hpp"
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

  // start-up: the logs, then Startup (startup.hpp) builds the plant
  void open_logs();
  // the loop
  void loop();
  void handle_events();
  void handle_event(const Event& e);
  void run_sdo_jobs();
  void drain_traces();
  void handle_signals();
  // Each bus's status as of the machine's last status().
  std::vector<const Status*> bus_statuses() const;
  // Every NMT command jouled sends, so that the bus's cycle can tell it from another master's.
  std::error_code send_nmt(std::size_t bus, canopen::NmtCommand command, unsigned node) override;
  // BusPort, for the control requests
  bool has_node(std::size_t bus, canopen::NodeId node) const override;
  void queue_sdo(std::size_t bus, ClientId client, const Json& id, const protocol::SdoRequest& request) override;
  void drop_client(ClientId client) override;
  void report_bus_health();

  config::Config config_;
  JouledLog log_{config_};
  ServiceStatus service_;  // what systemd hears: READY, STATUS, WATCHDOG, STOPPING
  std::unique_ptr<ControlServer> control_;
  Plant plant_;  // the buses, every bus's cycle, the real-time thread, what each drive's setup found
  std::size_t bus_of(std::size_t axis) const { return config_.axes[axis].bus; }
  const config::BusConfig& bus_config(std::size_t axis) const { return config_.buses[bus_of(axis)]; }
  SdoJobQueue& sdo_jobs(std::size_t axis) { return plant_.buses[bus_of(axis)].sdo_jobs; }
  MoveLog moves_;
  TraceWriter traces_{config_};
  // Holding brakes, their SDO writes under a client id of their own.
  static constexpr ClientId kBrakeClient = ~ClientId{0};
  std::unique_ptr<SdoPort> brake_sdo_;
  std::unique_ptr<BrakeSequencer> brakes_;
  static constexpr ClientId kHomingClient = ~ClientId{0} - 1;  // the homing's SDO writes
  std::unique_ptr<SdoPort> homing_sdo_;
  std::unique_ptr<HomingCoordinator> homing_;
  std::unique_ptr<Metrics> metrics_;  // counters for metrics.textfile (always kept)
  Clock::time_point next_metrics_{};
  void write_metrics(bool now);
  std::unique_ptr<MoveTracker> tracker_;
  std::unique_ptr<Identification> identification_;
  std::unique_ptr<EventReporter> reporter_;
  std::unique_ptr<Reconfigurer> reconfigurer_;
  std::unique_ptr<ControlService> control_service_;
  void make_components();
  // A node that booted again: its setup on a thread of its own, with a socket of its own.
  void start_setup(std::size_t axis, std::shared_ptr<Reconfigurer::Job> job);
  Lifecycle life_;  // the signals and the stop they start
};

}  // namespace joule::daemon
