// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's life as a service: its signals, taken through a signalfd in the worker loop (the
// real-time thread inherits the mask), and the stop they start. SIGTERM or SIGINT asks for the
// stop once (later ones change nothing); SIGHUP asks for the logs to be reopened. The stop ends
// when the cycle has finished its shutdown, or at its deadline. What systemd hears of it (READY,
// STATUS, WATCHDOG, STOPPING) goes through its ServiceStatus.

#include <chrono>

#include "joule/daemon/service_status.hpp"

namespace joule::daemon {

class Lifecycle {
 public:
  using Clock = std::chrono::steady_clock;
  Lifecycle() = default;  // the notifier from the environment
  ~Lifecycle();
  Lifecycle(const Lifecycle&) = delete;
  Lifecycle& operator=(const Lifecycle&) = delete;

  // From the calling thread on (and the threads it starts): SIGTERM, SIGINT and SIGHUP are
  // blocked and read from signal_fd(); SIGPIPE is ignored (a client gone is an error on its socket).
  void take_signals();
  int signal_fd() const noexcept { return fd_; }
  struct Received {
    bool hang_up = false;  // SIGHUP
    bool stop = false;     // the first SIGTERM or SIGINT
  };
  // What came since the last call (never blocks).
  Received read_signals() noexcept;

  ServiceStatus& service() noexcept { return service_; }

  bool stopping() const noexcept { return stopping_; }
  bool stopped() const noexcept { return stopped_; }
  // The stop's deadline (set when it begins; a later, longer one where brakes must engage first).
  void stop_by(Clock::time_point deadline) noexcept { deadline_ = deadline; }
  // True once the stop is over: the cycle finished its shutdown, or the deadline passed.
  bool end_stop_if(bool shutdown_complete, Clock::time_point now) noexcept {
    if (stopping_ && (shutdown_complete || now > deadline_)) stopped_ = true;
    return stopped_;
  }

 private:
  int fd_ = -1;
  ServiceStatus service_;
  bool stopping_ = false;
  bool stopped_ = false;
  Clock::time_point deadline_{};
};

}  // namespace joule::daemon
