// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/daemon.hpp"

// jouled's worker loop: signals, the cycle's events (moves that ended, faults, nodes that booted
// again and their reconfiguration), the bus's health, the traces and systemd notification.

#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/canopen/nmt.hpp"

namespace joule::daemon {
namespace {

constexpr auto kLoopTick = std::chrono::milliseconds{10};
constexpr auto kShutdownTimeout = std::chrono::seconds{10};

}  // namespace

Daemon::Daemon(config::Config config)
    : config_(std::move(config)),
      records_(config_, [this](const Json& e) { broadcast(e); }),
      sdo_(config_, [this](std::size_t bus) -> canopen::Master& { return *plant_.buses[bus].worker; }) {
  records_.log().use_journal_if_connected();
}

Daemon::~Daemon() {
  if (plant_.rt) plant_.rt->stop();
}

int Daemon::run() {
  JouledLog& log = records_.log();
  for (const auto& w : config_.warnings) log.log(Priority::kWarning, w);
  life_.take_signals();  // before any thread starts: the real-time thread inherits the mask

  // Everything that can fail without the bus is checked before it is touched.
  records_.open();
  control_ = std::make_unique<ControlServer>(config_.control.socket, config_.control.mode, config_.control.group);
  Startup(config_, log, life_.service().notifier(), plant_, *this, [this] { make_components(); }).run();
  AxisMask home_now = 0;  // homing: on_start, once every axis is enabled (the loop runs it)
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (config_.axes[i].homing && config_.axes[i].homing->on_start) home_now |= AxisMask{1} << i;
  }
  if (home_now != 0) homing_->start(home_now, std::nullopt, nullptr, Clock::now());
  std::string ready = std::to_string(config_.axes.size()) + " axes enabled";
  for (std::size_t b = 0; b < config_.buses.size(); ++b) {
    char one[200];
    std::snprintf(one, sizeof one, "%s SYNC every %.3g ms on %s from %s", b == 0 ? "," : ";",
                  std::chrono::duration<double, std::milli>(config_.buses[b].sync_period).count(),
                  config_.buses[b].interface.c_str(),
                  plant_.buses[b].kernel_sync ? "the kernel (CAN_BCM)" : "user space");
    ready += one;
  }
  log.log(Priority::kInfo, std::string("ready: ") + ready + ", control socket " + config_.control.socket,
          with_id(message_id::kReady));
  life_.service().notifier().ready(ready);
  loop();
  return 0;
}

// The worker's components, each with the ports it talks through (after the machine: the cycle
// is their command sink).
void Daemon::make_components() {
  JouledLog& log = records_.log();
  Machine& machine = *plant_.machine;
  const auto reply_to = [this](ClientId client, const Json& id, const Json& body) { reply(client, id, body); };
  brakes_ = std::make_unique<BrakeSequencer>(config_, machine, sdo_.brakes(), log);
  sdo_.brakes().deliver_to([this](const SdoCompletion& done) { brakes_->written(done, Clock::now()); });
  homing_ = std::make_unique<HomingCoordinator>(config_, machine, sdo_.homing(), log, *brakes_, reply_to);
  sdo_.homing().deliver_to([this](const SdoCompletion& done) { homing_->written(done, Clock::now()); });
  tracker_ = std::make_unique<MoveTracker>(
      config_, MoveTracker::Ports{machine, sdo_.profiles(), log, records_.moves(), records_.metrics(), reply_to,
                                  [this](const Json& event) { broadcast(event); }});
  sdo_.profiles().deliver_to([this](const SdoCompletion& done) { tracker_->written(done, Clock::now()); });
  reconfigurer_ = std::make_unique<Reconfigurer>(
      config_,
      Reconfigurer::Ports{
          machine, log,
          [this](std::size_t axis, std::shared_ptr<Reconfigurer::Job> job) { start_setup(axis, std::move(job)); },
          [this](std::size_t axis, const Configured& c) { apply_setup(config_, records_.log(), plant_, axis, c); },
          [this](std::size_t axis) {
            const config::AxisConfig& a = config_.axes[axis];
            (void)send_nmt(a.bus, canopen::NmtCommand::kStart, a.node);
          }});
  identification_ = std::make_unique<Identification>(
      config_, Identification::Ports{machine, machine, machine, *tracker_, *brakes_, log, reply_to});
  supply_log_ =
      std::make_unique<SupplyLog>(config_, records_.moves(), log, [this](const Json& event) { broadcast(event); });
  tracker_->on_tracked([this](std::uint32_t move, const PlannedMove& plan) { supply_log_->planned(move, plan); });
  tracker_->on_ended([this](std::uint32_t move, const std::vector<MoveRecord>& records, const std::string& refused) {
    identification_->on_move_ended(move, records, refused);
  });
  control_service_ = std::make_unique<ControlService>(
      config_,
      ControlService::Ports{machine, machine,
                            [this](std::size_t bus) -> const Status& { return plant_.machine->bus_status(bus); }, *this,
                            *brakes_, *homing_, *tracker_, *identification_, records_.moves(), log,
                            [this](ClientId c, const std::string& line) { control_->send(c, line); },
                            [this] { return life_.stopping(); }, [this] { return plant_.rt && plant_.rt->realtime(); },
                            [this] { return supply_log_->totals_json(plant_.machine->supply_status()); },
                            [this](std::size_t n) { return supply_log_->last(n); }});
}

void Daemon::reply(ClientId client, const Json& id, const Json& body) { control_service_->reply(client, id, body); }

void Daemon::broadcast(const Json& event) {
  if (control_service_) control_service_->broadcast(event);
}

std::error_code Daemon::send_nmt(std::size_t bus, canopen::NmtCommand command, unsigned node) {
  if (plant_.machine) plant_.machine->cycle(bus).expect_own_nmt();  // the cycle hears it and must know it is jouled's
  return plant_.buses[bus].worker_bus->send(canopen::nmt_frame(command, static_cast<canopen::NodeId>(node)));
}

// A node that booted again is set up on a thread of its own with its own socket (reconfigurer.hpp).
// The thread owns copies of what it needs and the job's state: it may outlive the loop.
void Daemon::start_setup(std::size_t axis, std::shared_ptr<Reconfigurer::Job> job) {
  const config::AxisConfig& a = config_.axes[axis];
  std::unique_ptr<canopen::Bus> bus;
  try {
    bus = open_bus(config_, plant_, a.bus, false);
    const std::array<canopen::Filter, 1> answers{
        canopen::Filter::standard(canopen::cob::sdo_tx(static_cast<canopen::NodeId>(a.node)))};
    if (auto ec = bus->set_filters(answers)) throw std::runtime_error("cannot set its CAN filter: " + ec.message());
    (void)bus->set_error_frames(false);
  } catch (const std::exception& e) {
    job->error = e.what();
    job->done.store(true, std::memory_order_release);
    return;
  }
  std::thread([job = std::move(job), bus = std::move(bus), axis_config = a,
               bus_config = config_.buses[a.bus]]() mutable {
    try {
      job->result = setup_axis(*bus, axis_config, bus_config);
    } catch (const std::exception& e) {
      job->error = e.what();
    }
    job->done.store(true, std::memory_order_release);
  }).detach();
}

// The cycle's socket, as the cycle copied its counters: error-passive and bus-off episodes and
// failed sends are named in the log (rate limited), not only counted in status.
void Daemon::report_bus_health() {
  (void)plant_.machine->status();  // every bus's, as of now
  for (std::size_t b = 0; b < plant_.buses.size(); ++b) {
    const canopen::BusStats& s = plant_.machine->bus_status(b).bus_stats;
    const std::string& bus = config_.buses[b].interface;
    canopen::BusStats& seen = plant_.buses[b].seen;
    JouledLog& log = records_.log();
    if (s.error_passive > seen.error_passive) {
      log.limited(Priority::kWarning, "passive " + bus,
                  bus + ": the CAN controller is error-passive (" + std::to_string(s.error_passive) +
                      " times so far): check termination, wiring and bit rate");
    }
    if (s.error_warning > seen.error_warning) {
      log.limited(Priority::kNotice, "warning " + bus, bus + ": the CAN controller reached its error warning level");
    }
    if (s.tx_failed > seen.tx_failed) {
      log.limited(Priority::kWarning, "tx " + bus,
                  bus + ": " + std::to_string(s.tx_failed - seen.tx_failed) + " frames could not be sent (" +
                      std::to_string(s.tx_failed) + " so far): the transmit queue is full or the bus is down");
    }
    seen = s;
  }
}

void Daemon::loop() {
  std::vector<pollfd> fds;
  while (!life_.stopped()) {
    fds.clear();
    fds.push_back({life_.signal_fd(), POLLIN, 0});
    for (const BusLink& b : plant_.buses) {
      fds.push_back({b.worker_bus->native_handle(), POLLIN, 0});
      if (b.trace) fds.push_back({b.trace->native_handle(), POLLIN, 0});
    }
    control_->add_pollfds(fds);
    (void)::poll(fds.data(), fds.size(), static_cast<int>(kLoopTick.count()));
    if (fds[0].revents) handle_signals();
    for (BusLink& b : plant_.buses) b.worker->process(Clock::now());
    run_sdo_jobs();
    brakes_->update(plant_.machine->status(), Clock::now());
    homing_->update(plant_.machine->status(), Clock::now(), life_.stopping());
    control_->handle(fds, *control_service_);
    handle_events();
    if (!life_.stopping()) reconfigurer_->update(Clock::now());
    report_bus_health();
    drain_traces();
    control_service_->update(Clock::now());
    life_.service().update(plant_.machine->status(), config_.axes.size(), Clock::now(), life_.stopping());
    const Status& now_status = plant_.machine->status();  // first: the buses' own are copied with it
    if (!config_.dc_buses.empty()) records_.metrics().supply_totals(plant_.machine->supply_status());
    records_.write_metrics(now_status, bus_statuses(), Clock::now(), false);
    if (life_.end_stop_if(plant_.machine->shutdown_complete(), Clock::now())) handle_events();
  }
  plant_.rt->stop();
  // A setup still running on its thread uses the bus (the simulated one lives in this object):
  // given a bounded time to end.
  for (int i = 0; i < 300 && reconfigurer_->running(); ++i) ::usleep(10000);
  handle_events();
  drain_traces();
  tracker_->abandon("jouled stopped before the move ended");
  records_.close();
  const Status& final_status = plant_.machine->status();                     // first: the buses' own are copied with it
  records_.write_metrics(final_status, bus_statuses(), Clock::now(), true);  // the final counts
  if (plant_.machine->shutdown_complete()) {
    records_.log().log(Priority::kInfo, "stopped: drives disabled", with_id(message_id::kStopped));
  } else {
    records_.log().log(
        Priority::kError,
        "stopped without the drives' confirmation that they left Operation Enabled (the cycle did not finish its "
        "shutdown in time); each drive's own reaction to the lost master heartbeat (0x6007) takes over",
        with_id(message_id::kStopped));
  }
}

std::vector<const Status*> Daemon::bus_statuses() const {
  std::vector<const Status*> out;
  for (std::size_t b = 0; b < plant_.buses.size(); ++b) out.push_back(&plant_.machine->bus_status(b));
  return out;
}

void Daemon::handle_signals() {
  const Lifecycle::Received r = life_.read_signals();
  if (r.hang_up) records_.reopen();
  if (r.stop) {
    life_.stop_by(Clock::now() + kShutdownTimeout);
    identification_->abort("jouled is stopping");
    life_.service().notifier().stopping("ramping down and disabling the drives");
    records_.log().log(Priority::kInfo, "stopping: ramping moving axes down and disabling the drives",
                       with_id(message_id::kStopping));
    // Axes with a brake come to rest and are held until it has engaged; then all are disabled.
    life_.stop_by(brakes_->begin_shutdown(plant_.machine->status(), Clock::now()) + kShutdownTimeout);
  }
}

void Daemon::drain_traces() {
  std::array<canopen::Bus*, config::kMaxBuses> sockets{};
  for (std::size_t b = 0; b < plant_.buses.size() && b < sockets.size(); ++b) sockets[b] = plant_.buses[b].trace.get();
  records_.drain_traces([this](TraceSample& t) { return plant_.machine->next_trace(t); },
                        [this](const TraceSample& t) { identification_->on_sample(t); },
                        std::span<canopen::Bus* const>(sockets.data(), std::min(plant_.buses.size(), sockets.size())));
}

void Daemon::handle_events() {
  Event e;
  // Bounded per pass: a flood of events (EMCYs, rejected feedback) leaves the loop its signals.
  for (int n = 0; n < 4096 && plant_.machine->next_event(e); ++n) handle_event(e);
  SupplyWindow w;
  for (int n = 0; n < 64 && plant_.machine->next_supply_window(w); ++n) supply_log_->on_window(w);
}

void Daemon::handle_event(const Event& e) {
  switch (e.type) {
    case Event::Type::kMoveFinished: tracker_->on_finished(e, plant_.machine->status()); break;
    case Event::Type::kJogStarted: tracker_->track_jog(e.move_id, e.axis, plant_.machine->status()); break;
    case Event::Type::kMoveRefused: tracker_->on_refused(e); break;
    case Event::Type::kBooted:
      if (life_.stopping()) break;
      records_.log().log(
          Priority::kWarning,
          "axis '" + config_.axes[e.axis].name + "' (node " + std::to_string(config_.axes[e.axis].node) +
              "): booted again (reset or power cycle); configuring it again" +
              (config_.axes[e.axis].needs_homing()
                   ? "; its incremental encoder lost its reference: it moves again once homed (joulectl home " +
                         config_.axes[e.axis].name + ")"
                   : ""),
          records_.log().axis_fields(e.axis, message_id::kBooted));
      reconfigurer_->booted(e.axis, Clock::now());
      break;
    case Event::Type::kShutdownComplete: break;
    case Event::Type::kHomingFinished:
    case Event::Type::kHomingRefused: homing_->on_event(e, Clock::now()); break;
    default: (void)records_.report(e); break;  // news: the journal and the watchers
  }
}

}  // namespace joule::daemon
