#include "joule/daemon/daemon.hpp"

// jouled's worker loop: signals, the cycle's events (moves that ended, faults, nodes that booted
// again and their reconfiguration), the bus's health, the traces and systemd notification.

#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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

std::error_code Daemon::send_nmt(std::size_t bus, canopen::NmtCommand command, unsigned node) {
  if (machine_) machine_->cycle(bus).expect_own_nmt();  // the cycle hears it and must know it is jouled's
  return buses_[bus].worker_bus->send(canopen::nmt_frame(command, static_cast<canopen::NodeId>(node)));
}

// A node that booted again is set up on a thread of its own with its own socket (reconfigurer.hpp).
// The thread owns copies of what it needs and the job's state: it may outlive the loop.
void Daemon::start_setup(std::size_t axis, std::shared_ptr<Reconfigurer::Job> job) {
  const config::AxisConfig& a = config_.axes[axis];
  std::unique_ptr<canopen::Bus> bus;
  try {
    bus = open_bus(a.bus, false);
    const std::array<canopen::Filter, 1> answers{
        canopen::Filter::standard(canopen::cob::sdo_tx(static_cast<canopen::NodeId>(a.node)))};
    if (auto ec = bus->set_filters(answers)) throw std::runtime_error("cannot set its CAN filter: " + ec.message());
    (void)bus->set_error_frames(false);
  } catch (const std::exception& e) {
    job->error = e.what();
    job->done.store(true, std::memory_order_release);
    return;
  }
  std::thread([job = std::move(job), bus = std::move(bus), axis_config = a, bus_config = bus_config(axis)]() mutable {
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
  (void)machine_->status();  // every bus's, as of now
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    const canopen::BusStats& s = machine_->bus_status(b).bus_stats;
    const std::string& bus = config_.buses[b].interface;
    canopen::BusStats& seen = buses_[b].seen;
    if (s.error_passive > seen.error_passive) {
      log_.limited(Priority::kWarning, "passive " + bus,
                   bus + ": the CAN controller is error-passive (" + std::to_string(s.error_passive) +
                       " times so far): check termination, wiring and bit rate");
    }
    if (s.error_warning > seen.error_warning) {
      log_.limited(Priority::kNotice, "warning " + bus, bus + ": the CAN controller reached its error warning level");
    }
    if (s.tx_failed > seen.tx_failed) {
      log_.limited(Priority::kWarning, "tx " + bus,
                   bus + ": " + std::to_string(s.tx_failed - seen.tx_failed) + " frames could not be sent (" +
                       std::to_string(s.tx_failed) + " so far): the transmit queue is full or the bus is down");
    }
    seen = s;
  }
}

void Daemon::loop() {
  std::vector<pollfd> fds;
  while (!stopped_) {
    fds.clear();
    fds.push_back({signal_fd_, POLLIN, 0});
    for (const BusLink& b : buses_) {
      fds.push_back({b.worker_bus->native_handle(), POLLIN, 0});
      if (b.trace) fds.push_back({b.trace->native_handle(), POLLIN, 0});
    }
    control_->add_pollfds(fds);
    (void)::poll(fds.data(), fds.size(), static_cast<int>(kLoopTick.count()));
    if (fds[0].revents) handle_signals();
    for (BusLink& b : buses_) b.worker->process(Clock::now());
    run_sdo_jobs();
    brakes_->update(machine_->status(), Clock::now());
    homing_->update(machine_->status(), Clock::now(), stopping_);
    control_->handle(fds, *control_service_);
    handle_events();
    if (!stopping_) reconfigurer_->update(Clock::now());
    report_bus_health();
    drain_traces();
    control_service_->update(Clock::now());
    update_notify();
    write_metrics(false);
    if (stopping_ && (machine_->shutdown_complete() || Clock::now() > stop_deadline_)) {
      handle_events();
      stopped_ = true;
    }
  }
  rt_->stop();
  // A setup still running on its thread uses the bus (the simulated one lives in this object):
  // given a bounded time to end.
  for (int i = 0; i < 300 && reconfigurer_->running(); ++i) ::usleep(10000);
  handle_events();
  drain_traces();
  tracker_->abandon("jouled stopped before the move ended");
  moves_.close();
  trace_csv_.close();
  trace_candump_.close();
  write_metrics(true);  // the final counts
  if (machine_->shutdown_complete()) {
    log_.log(Priority::kInfo, "stopped: drives disabled", with_id(message_id::kStopped));
  } else {
    log_.log(Priority::kError,
             "stopped without the drives' confirmation that they left Operation Enabled (the cycle did not finish its "
             "shutdown in time); each drive's own reaction to the lost master heartbeat (0x6007) takes over",
             with_id(message_id::kStopped));
  }
}

void Daemon::write_metrics(bool now) {
  if (config_.metrics.textfile.empty()) return;
  const auto t = Clock::now();
  if (!now && t < next_metrics_) return;
  next_metrics_ = t + config_.metrics.period;
  if (const std::error_code ec = metrics_->write(config_.metrics.textfile, machine_->status(), bus_statuses())) {
    log_.limited(Priority::kWarning, "metrics",
                 "cannot write the metrics to " + config_.metrics.textfile + ": " + ec.message() +
                     " (jouled needs write access to its directory: a temporary file is renamed over it)",
                 with_id(message_id::kLogError));
  }
}

std::vector<const Status*> Daemon::bus_statuses() const {
  std::vector<const Status*> out;
  for (std::size_t b = 0; b < buses_.size(); ++b) out.push_back(&machine_->bus_status(b));
  return out;
}

void Daemon::handle_signals() {
  signalfd_siginfo si{};
  while (::read(signal_fd_, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
    if (si.ssi_signo == SIGHUP) {
      moves_.reopen();
      if (trace_csv_.is_open()) trace_csv_.reopen();
      if (trace_candump_.is_open()) trace_candump_.reopen();
      log_.log(Priority::kInfo, "SIGHUP: logs reopened");
    } else if (!stopping_) {
      stopping_ = true;
      stop_deadline_ = Clock::now() + kShutdownTimeout;
      identification_->abort("jouled is stopping");
      notify_.stopping("ramping down and disabling the drives");
      log_.log(Priority::kInfo, "stopping: ramping moving axes down and disabling the drives",
               with_id(message_id::kStopping));
      // Axes with a brake come to rest and are held until it has engaged; then all are disabled.
      stop_deadline_ = brakes_->begin_shutdown(machine_->status(), Clock::now()) + kShutdownTimeout;
    }
  }
}

void Daemon::update_notify() {
  notify_.flush();
  const Status& s = machine_->status();
  const auto now = Clock::now();
  if (const auto interval = notify_.watchdog_interval()) {
    // WATCHDOG=1 only while the cycle makes progress: a stuck RT thread lets systemd restart us.
    if (now - last_watchdog_ >= *interval && s.cycle != watchdog_cycle_) {
      notify_.watchdog();
      last_watchdog_ = now;
      watchdog_cycle_ = s.cycle;
    }
  }
  if (now < next_status_ || stopping_) return;
  next_status_ = now + std::chrono::seconds{1};
  unsigned enabled = 0, moving = 0, faults = 0, lost = 0, unhomed = 0;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    enabled += a.state == drives::State::kOperationEnabled;
    moving += a.phase != Phase::kHolding;
    faults += a.state == drives::State::kFault;
    lost += a.lost;
    unhomed += !a.homed;
  }
  char b[220];
  std::snprintf(b, sizeof b,
                "%u/%zu axes enabled, %u moving, %u fault, %u lost, %u not homed; worst latency %lld us, %llu overruns",
                enabled, config_.axes.size(), moving, faults, lost, unhomed,
                static_cast<long long>(s.stats.worst_latency_ns / 1000),
                static_cast<unsigned long long>(s.stats.overruns));
  notify_.status(b);
}

// Bounded per pass of the loop: a bus busier than the trace can be written (a slow disk, a slow
// CPU) must not keep the loop from signals and clients. What the trace socket cannot hold, the
// kernel drops; what the cycle's trace queue cannot, the cycle counts (trace_dropped).
void Daemon::drain_traces() {
  constexpr std::size_t kSamplesPerPass = 4096;
  constexpr std::size_t kFramesPerPass = 1024;
  TraceSample t;
  std::string lines;
  for (std::size_t n = 0; n < kSamplesPerPass && machine_->next_trace(t); ++n) {
    identification_->on_sample(t);
    if (!trace_csv_.is_open()) continue;
    if (!lines.empty()) lines += '\n';
    lines += trace_csv_row(t, config_.axes[t.axis].name);
  }
  if (!lines.empty()) (void)trace_csv_.write(lines);  // a failure keeps the lines (LogFile holds them)
  std::array<canopen::ReceivedFrame, 64> batch;
  lines.clear();
  std::error_code ec;
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    if (!buses_[b].trace) continue;
    for (std::size_t total = 0; total < kFramesPerPass;) {
      const std::size_t got = buses_[b].trace->receive_batch(batch, ec);
      for (std::size_t k = 0; k < got; ++k) {
        canopen::LogEntry e;
        e.timestamp = batch[k].timestamp;
        e.interface = config_.buses[b].interface;
        e.frame = batch[k].frame;
        if (!lines.empty()) lines += '\n';
        lines += canopen::format_log_line(e);
      }
      total += got;
      if (got < batch.size()) break;
    }
  }
  if (!lines.empty()) (void)trace_candump_.write(lines);
}

void Daemon::handle_events() {
  Event e;
  // Bounded per pass: a flood of events (EMCYs, rejected feedback) leaves the loop its signals.
  for (int n = 0; n < 4096 && machine_->next_event(e); ++n) handle_event(e);
}

void Daemon::handle_event(const Event& e) {
  switch (e.type) {
    case Event::Type::kMoveFinished: tracker_->on_finished(e, machine_->status()); break;
    case Event::Type::kMoveRefused: tracker_->on_refused(e); break;
    case Event::Type::kBooted:
      if (stopping_) break;
      log_.log(Priority::kWarning,
               "axis '" + config_.axes[e.axis].name + "' (node " + std::to_string(config_.axes[e.axis].node) +
                   "): booted again (reset or power cycle); configuring it again" +
                   (config_.axes[e.axis].needs_homing()
                        ? "; its incremental encoder lost its reference: it moves again once homed (joulectl home " +
                              config_.axes[e.axis].name + ")"
                        : ""),
               log_.axis_fields(e.axis, message_id::kBooted));
      reconfigurer_->booted(e.axis, Clock::now());
      break;
    case Event::Type::kShutdownComplete: break;
    case Event::Type::kHomingFinished:
    case Event::Type::kHomingRefused: homing_->on_event(e, Clock::now()); break;
    default: (void)reporter_->report(e); break;  // news: the journal and the watchers
  }
}

}  // namespace joule::daemon
