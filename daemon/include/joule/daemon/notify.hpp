#pragma once
// The systemd notification protocol (sd_notify(3)): READY=1, STATUS=, WATCHDOG=1, STOPPING=1
// over the datagram socket in $NOTIFY_SOCKET. Without it (not started by systemd) every call
// does nothing. The watchdog interval comes from $WATCHDOG_USEC.

#include <chrono>
#include <optional>
#include <string>

namespace joule::daemon {

class Notifier {
 public:
  Notifier();
  bool enabled() const noexcept { return enabled_; }
  // How often to send WATCHDOG=1 (half the service's WatchdogSec), when systemd asks for it.
  std::optional<std::chrono::microseconds> watchdog_interval() const noexcept { return watchdog_; }

  void ready(const std::string& status);
  void status(const std::string& status);
  void watchdog();
  void stopping(const std::string& status);

 private:
  void send(const std::string& message);
  bool enabled_ = false;
  std::optional<std::chrono::microseconds> watchdog_;
  std::string last_status_;
};

}  // namespace joule::daemon
