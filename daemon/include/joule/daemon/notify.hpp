// SPDX-License-Identifier: Apache-2.0
#pragma once
// The systemd notification protocol (sd_notify(3)): READY=1, STATUS=, WATCHDOG=1, STOPPING=1
// as datagrams to the socket in $NOTIFY_SOCKET (a path, or '@' for the abstract namespace).
// Without it (not started by systemd) every call does nothing. The watchdog interval comes from
// $WATCHDOG_USEC (libsystemd's sd_watchdog_enabled).
//
// Sending never blocks: sd_notify(3) itself waits when the manager's queue is full, which would
// stall the worker loop (the control socket, the energy log) behind it. A message that does not
// fit yet waits here and goes out on the next flush(); only the newest STATUS= and one
// WATCHDOG=1 are kept waiting, READY=1 and STOPPING=1 always.

#include <chrono>
#include <deque>
#include <optional>
#include <string>

namespace joule::daemon {

class Notifier {
 public:
  Notifier();  // from the environment
  explicit Notifier(const std::string& socket_path, std::optional<std::chrono::microseconds> watchdog = std::nullopt);
  ~Notifier();
  Notifier(const Notifier&) = delete;
  Notifier& operator=(const Notifier&) = delete;

  bool enabled() const noexcept { return fd_ >= 0; }
  // How often to send WATCHDOG=1 (half the service's WatchdogSec), when systemd asks for it.
  std::optional<std::chrono::microseconds> watchdog_interval() const noexcept { return watchdog_; }

  void ready(const std::string& status);
  void status(const std::string& status);
  void watchdog();
  void stopping(const std::string& status);
  // Sends what is waiting; true when nothing is left.
  bool flush();
  std::size_t waiting() const noexcept { return pending_.size(); }

 private:
  void queue(std::string message);
  int fd_ = -1;
  std::string address_;  // sockaddr_un path bytes ('\0' first for the abstract namespace)
  std::optional<std::chrono::microseconds> watchdog_;
  std::string last_status_;
  std::deque<std::string> pending_;
};

}  // namespace joule::daemon
