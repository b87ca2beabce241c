// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/service_status.hpp"

#include <cstdio>

namespace joule::daemon {

void ServiceStatus::update(const Status& s, std::size_t axes, Clock::time_point now, bool stopping) {
  notifier_.flush();
  if (const auto interval = notifier_.watchdog_interval()) {
    if (now - last_watchdog_ >= *interval && s.cycle != watchdog_cycle_) {
      notifier_.watchdog();
      last_watchdog_ = now;
      watchdog_cycle_ = s.cycle;
    }
  }
  if (now < next_status_ || stopping) return;
  next_status_ = now + std::chrono::seconds{1};
  unsigned enabled = 0, moving = 0, faults = 0, lost = 0, unhomed = 0;
  for (std::size_t i = 0; i < axes && i < s.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    enabled += a.state == drives::State::kOperationEnabled;
    moving += a.phase != Phase::kHolding;
    faults += a.state == drives::State::kFault;
    lost += a.lost;
    unhomed += !a.homed;
  }
  char b[220];
  std::snprintf(b, sizeof b,
                "%u/%zu axes enabled, %u moving, %u fault, %u lost, %u not homed; worst latency %lld us, %llu overruns",
                enabled, axes, moving, faults, lost, unhomed, static_cast<long long>(s.stats.worst_latency_ns / 1000),
                static_cast<unsigned long long>(s.stats.overruns));
  notifier_.status(b);
}

}  // namespace joule::daemon
