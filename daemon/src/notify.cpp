#include "joule/daemon/notify.hpp"

#include <systemd/sd-daemon.h>

#include <cstdlib>

namespace joule::daemon {

Notifier::Notifier() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  enabled_ = socket != nullptr && *socket != '\0';
  std::uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) watchdog_ = std::chrono::microseconds{usec / 2};
}

void Notifier::send(const std::string& message) {
  if (enabled_) (void)sd_notify(0, message.c_str());
}

void Notifier::ready(const std::string& s) {
  last_status_ = s;
  send("READY=1\nSTATUS=" + s);
}

void Notifier::status(const std::string& s) {
  if (s == last_status_) return;
  last_status_ = s;
  send("STATUS=" + s);
}

void Notifier::watchdog() { send("WATCHDOG=1"); }

void Notifier::stopping(const std::string& s) {
  last_status_ = s;
  send("STOPPING=1\nSTATUS=" + s);
}

}  // namespace joule::daemon
