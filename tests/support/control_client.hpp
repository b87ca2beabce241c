// SPDX-License-Identifier: Apache-2.0
#pragma once
// A client of jouled's control socket for the tests: JSON lines over a Unix stream socket, as
// joulectl speaks them.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace joule::testing {

using namespace std::chrono_literals;
using Json = nlohmann::json;

class Control {
 public:
  explicit Control(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Control() { ::close(fd_); }
  bool connected() const { return connected_; }
  void send_raw(const std::string& bytes) { (void)!::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL); }
  std::optional<Json> next(std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (const auto nl = buffer_.find('\n'); nl != std::string::npos) {
        const std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return Json::parse(line, nullptr, false);
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
      if (left <= 0ms) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char b[65536];
      const ssize_t n = ::read(fd_, b, sizeof b);
      if (n <= 0) return std::nullopt;
      buffer_.append(b, static_cast<std::size_t>(n));
    }
  }
  // One request; the answer with the same id (events in between are skipped).
  Json call(Json request, std::chrono::milliseconds timeout = 15s) {
    request["id"] = ++id_;
    send_raw(request.dump() + "\n");
    while (auto a = next(timeout)) {
      if (a->is_object() && a->contains("id") && (*a)["id"] == id_ && !a->value("accepted", false)) return *a;
    }
    return Json{{"ok", false}, {"error", "no answer"}};
  }

 private:
  int fd_ = -1;
  bool connected_ = false;
  int id_ = 0;
  std::string buffer_;
};

// The shared supply's record (`energy`'s dc_bus_records) of the busy period that holds the move
// with this id, as jouled writes it once the supply's axes rest; null after 10 s without one.
inline Json dc_bus_record_of(Control& control, const Json& move) {
  for (int i = 0; i < 200; ++i) {
    const Json e = control.call({{"cmd", "energy"}, {"last", 8}});
    for (const Json& r : e.value("dc_bus_records", Json::array())) {
      for (const Json& id : r["moves"]) {
        if (id == move) return r;
      }
    }
    ::usleep(50000);
  }
  return Json();
}

}  // namespace joule::testing
