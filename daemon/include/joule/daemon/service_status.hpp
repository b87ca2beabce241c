// SPDX-License-Identifier: Apache-2.0
#pragma once
// What systemd hears of jouled once it runs (sd_notify(3) through a Notifier it owns): WATCHDOG=1
// only while the cycle makes progress, so that a stuck real-time thread lets systemd restart the
// service, and once a second a STATUS= line with the axes' counts and the cycle's timing.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "joule/daemon/cycle_messages.hpp"
#include "joule/daemon/notify.hpp"

namespace joule::daemon {

class ServiceStatus {
 public:
  using Clock = std::chrono::steady_clock;
  ServiceStatus() = default;  // the notifier from the environment
  // For tests: a notifier on this socket, with this watchdog interval.
  ServiceStatus(const std::string& socket_path, std::optional<std::chrono::microseconds> watchdog)
      : notifier_(socket_path, watchdog) {}

  Notifier& notifier() noexcept { return notifier_; }
  // Once a pass of the worker loop: what is waiting goes out, the watchdog when the cycle moved on
  // since the last one, and the status line when a second has passed (not while stopping: the
  // STOPPING=1 line stands). `axes`: how many of the status's axes are configured.
  void update(const Status& status, std::size_t axes, Clock::time_point now, bool stopping);

 private:
  Notifier notifier_;
  Clock::time_point last_watchdog_{};
  std::uint64_t watchdog_cycle_ = 0;
  Clock::time_point next_status_{};
};

}  // namespace joule::daemon
