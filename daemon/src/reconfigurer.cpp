// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/reconfigurer.hpp"

#include <algorithm>

namespace joule::daemon {

void Reconfigurer::booted(std::size_t axis, Clock::time_point now) {
  if (auto it = axes_.find(axis); it != axes_.end()) {
    if (it->second.job) it->second.again = true;  // what the running setup did is lost with the reboot
    it->second.enable_only = false;               // configured before this boot: again
  } else {
    Axis r;
    r.next = now;
    axes_.emplace(axis, r);
  }
  update(now);
}

bool Reconfigurer::busy(std::size_t bus, canopen::NodeId node) const {
  for (const auto& [axis, r] : axes_) {
    if (r.job && config_.axes[axis].bus == bus && config_.axes[axis].node == node) return true;
  }
  return false;
}

bool Reconfigurer::running() const {
  return std::any_of(axes_.begin(), axes_.end(),
                     [](const auto& a) { return a.second.job && !a.second.job->done.load(std::memory_order_acquire); });
}

bool Reconfigurer::enable(std::size_t axis) {
  Command c;
  c.type = Command::Type::kEnable;
  c.axes = AxisMask{1} << axis;
  return ports_.cycle.submit(c);
}

bool Reconfigurer::finished(std::size_t axis, Axis& r, Clock::time_point now) {
  const config::AxisConfig& a = config_.axes[axis];
  const std::string who = "axis '" + a.name + "' (node " + std::to_string(a.node) + ")";
  const std::shared_ptr<Job> job = std::move(r.job);
  r.job.reset();
  if (r.again) {
    r.again = false;
    r.next = now;  // at once, on the next pass
    return false;
  }
  if (!job->error.empty()) {
    ports_.log.log(Priority::kError,
                   who + ": reconfiguration failed (attempt " + std::to_string(r.attempts) + "): " + job->error +
                       "; next in " + std::to_string(r.delay.count()) + " ms",
                   axis);
    r.next = now + r.delay;
    r.delay = std::min(2 * r.delay, kLongestDelay);
    return false;
  }
  ports_.apply(axis, job->result);
  ports_.start_node(axis);
  if (!enable(axis)) {  // configured: only the enable is missing, tried again on the next pass
    ports_.log.log(Priority::kWarning,
                   who + ": configured, but the cycle's command queue is full: enabling it on the next pass", axis);
    r.next = now;
    r.enable_only = true;
    return false;
  }
  if (r.attempts > 1)
    ports_.log.log(Priority::kNotice, who + ": configured again after " + std::to_string(r.attempts) + " attempts",
                   axis);
  return true;
}

void Reconfigurer::update(Clock::time_point now) {
  for (auto it = axes_.begin(); it != axes_.end();) {
    Axis& r = it->second;
    const std::size_t axis = it->first;
    bool done = false;
    if (r.enable_only && !r.job) {
      done = enable(axis);
    } else if (!r.job) {
      if (now >= r.next) {
        ++r.attempts;
        r.job = std::make_shared<Job>();
        ports_.start_setup(axis, r.job);
      }
    } else if (r.job->done.load(std::memory_order_acquire)) {
      done = finished(axis, r, now);
    }
    it = done ? axes_.erase(it) : std::next(it);
  }
}

}  // namespace joule::daemon
