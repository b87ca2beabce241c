// SPDX-License-Identifier: Apache-2.0
#pragma once
// Clients that `watch`: every event goes to each of them as a line answering its watch request,
// and the status at the shortest period any of them asked for. Worker thread only.

#include <chrono>
#include <functional>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "joule/daemon/control_server.hpp"

namespace joule::daemon {

class Watchers {
 public:
  using Clock = std::chrono::steady_clock;
  using Json = nlohmann::json;
  using Send = std::function<void(ClientId client, const std::string& line)>;

  explicit Watchers(Send send) : send_(std::move(send)) {}
  // A new watcher gets a status at the next update, whatever the others' period had scheduled.
  void watch(ClientId client, Json id, std::chrono::milliseconds period) {
    watchers_[client] = {std::move(id), period};
    next_ = Clock::time_point{};
  }
  void unwatch(ClientId client) { watchers_.erase(client); }
  // To every watcher, as an answer to its watch request.
  void broadcast(const Json& event) const;
  // True once the shortest period asked for has passed since the last true.
  bool status_due(Clock::time_point now);
  std::size_t size() const noexcept { return watchers_.size(); }

 private:
  struct Watch {
    Json id;
    std::chrono::milliseconds period;
  };
  Send send_;
  std::map<ClientId, Watch> watchers_;
  Clock::time_point next_{};
};

}  // namespace joule::daemon
