// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/axis_waiters.hpp"

#include <algorithm>
#include <string>

#include "joule/canopen/hex.hpp"

namespace joule::daemon {

void AxisWaiters::add(Until until, ClientId client, Json id, AxisMask axes, Clock::time_point deadline) {
  waiters_.push_back({until, client, std::move(id), axes, deadline});
}

void AxisWaiters::forget(ClientId client) {
  std::erase_if(waiters_, [&](const Waiter& w) { return w.client == client; });
}

bool AxisWaiters::answer(const Waiter& w, const Status& s, Clock::time_point now) {
  bool done = true;
  std::string failure;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if ((w.axes & (AxisMask{1} << i)) == 0) continue;
    const AxisStatus& a = s.axes[i];
    switch (w.until) {
      case Until::kEnabled:
        if (a.enable == drives::EnableStatus::kFailed)
          failure = "axis '" + config_.axes[i].name + "' cannot be enabled (state " +
                    std::string(drives::to_string(a.state)) + ", error code " + canopen::hex16(a.last_error_code) + ")";
        done = done && a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled &&
               a.phase == Phase::kHolding;
        break;
      case Until::kDisabled: done = done && a.state != drives::State::kOperationEnabled; break;
      case Until::kHolding: done = done && a.phase == Phase::kHolding; break;
    }
  }
  if (!failure.empty()) {
    reply_(w.client, w.id, {{"ok", false}, {"error", failure}});
  } else if (done) {
    reply_(w.client, w.id, {{"ok", true}});
  } else if (now > w.deadline) {
    reply_(w.client, w.id, {{"ok", false}, {"error", "timed out waiting for the axes"}});
  } else {
    return false;
  }
  return true;
}

void AxisWaiters::update(const Status& status, Clock::time_point now) {
  std::erase_if(waiters_, [&](const Waiter& w) { return answer(w, status, now); });
}

}  // namespace joule::daemon
