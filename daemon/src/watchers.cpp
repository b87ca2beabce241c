// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/watchers.hpp"

#include <algorithm>

#include "joule/daemon/control_protocol.hpp"

namespace joule::daemon {

void Watchers::broadcast(const Json& event) const {
  for (const auto& [client, w] : watchers_) send_(client, protocol::reply_line(w.id, event));
}

bool Watchers::status_due(Clock::time_point now) {
  if (watchers_.empty() || now < next_) return false;
  std::chrono::milliseconds shortest{60000};
  for (const auto& [c, w] : watchers_) shortest = std::min(shortest, w.period);
  next_ = now + shortest;
  return true;
}

}  // namespace joule::daemon
