// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/notify.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstddef>
#include <cstdlib>
#include <cstring>

namespace joule::daemon {
namespace {

std::optional<std::chrono::microseconds> watchdog_from_environment() {
  std::uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) return std::chrono::microseconds{usec / 2};
  return std::nullopt;
}

std::string socket_from_environment() {
  const char* s = std::getenv("NOTIFY_SOCKET");
  return s ? s : "";
}

}  // namespace

Notifier::Notifier() : Notifier(socket_from_environment(), watchdog_from_environment()) {}

Notifier::Notifier(const std::string& path, std::optional<std::chrono::microseconds> watchdog) : watchdog_(watchdog) {
  if (path.empty() || path.size() >= sizeof(sockaddr_un::sun_path)) return;
  if (path[0] != '/' && path[0] != '@') return;
  address_ = path;
  if (address_[0] == '@') address_[0] = '\0';
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
}

Notifier::~Notifier() {
  flush();
  if (fd_ >= 0) ::close(fd_);
}

void Notifier::queue(std::string message) {
  if (fd_ < 0) return;
  // Only the newest status and one watchdog ping are worth sending late.
  if (message == "WATCHDOG=1" && std::find(pending_.begin(), pending_.end(), message) != pending_.end()) return;
  if (message.rfind("STATUS=", 0) == 0) {
    std::erase_if(pending_, [](const std::string& m) { return m.rfind("STATUS=", 0) == 0; });
  }
  pending_.push_back(std::move(message));
  flush();
}

bool Notifier::flush() {
  if (fd_ < 0) return true;
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::memcpy(a.sun_path, address_.data(), address_.size());
  const auto length =
      static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + address_.size() + (address_[0] == '\0' ? 0 : 1));
  while (!pending_.empty()) {
    const std::string& m = pending_.front();
    if (::sendto(fd_, m.data(), m.size(), MSG_DONTWAIT | MSG_NOSIGNAL, reinterpret_cast<const sockaddr*>(&a), length) <
        0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return false;  // the manager is busy: later
    }
    pending_.pop_front();  // sent, or refused for good (no manager any more)
  }
  return true;
}

void Notifier::ready(const std::string& s) {
  last_status_ = s;
  queue("READY=1\nSTATUS=" + s);
}

void Notifier::status(const std::string& s) {
  if (s == last_status_) return;
  last_status_ = s;
  queue("STATUS=" + s);
}

void Notifier::watchdog() { queue("WATCHDOG=1"); }

void Notifier::stopping(const std::string& s) {
  last_status_ = s;
  queue("STOPPING=1\nSTATUS=" + s);
}

}  // namespace joule::daemon
