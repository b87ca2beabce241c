// SPDX-License-Identifier: Apache-2.0
#pragma once
// Clients that wait for axes to reach a state (`enable --wait`, `disable --wait`, `stop --wait`):
// each answered once its axes are there, at the first failure (an enable that failed, with why),
// or at its deadline. Worker thread only.

#include <chrono>
#include <functional>
#include <vector>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/control_server.hpp"
#include "joule/daemon/cycle_messages.hpp"

namespace joule::daemon {

// How long an enable (or a disable, a stop) may take before its waiting client is told.
inline constexpr auto kEnableWait = std::chrono::seconds{10};

class AxisWaiters {
 public:
  using Clock = std::chrono::steady_clock;
  using Json = nlohmann::json;
  using Reply = std::function<void(ClientId client, const Json& id, const Json& body)>;
  // kEnabled: Operation Enabled and at rest (a motor turning when enabled is ramped down first).
  enum class Until : std::uint8_t { kEnabled, kDisabled, kHolding };

  AxisWaiters(const config::Config& config, Reply reply) : config_(config), reply_(std::move(reply)) {}
  void add(Until until, ClientId client, Json id, AxisMask axes, Clock::time_point deadline);
  // Answers those whose axes got there, failed, or ran out of time.
  void update(const Status& status, Clock::time_point now);
  void forget(ClientId client);
  std::size_t size() const noexcept { return waiters_.size(); }

 private:
  struct Waiter {
    Until until;
    ClientId client;
    Json id;
    AxisMask axes;
    Clock::time_point deadline;
  };
  // True when it was answered.
  bool answer(const Waiter& w, const Status& status, Clock::time_point now);

  const config::Config& config_;
  Reply reply_;
  std::vector<Waiter> waiters_;
};

}  // namespace joule::daemon
