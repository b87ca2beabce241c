// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/dc_link.hpp"

#include <algorithm>
#include <cmath>
#include <map>

namespace joule::vdrive {

DcLink::DcLink(std::string name, double servo_rate_hz)
    : name_(std::move(name)),
      step_ns_(std::max<std::int64_t>(1, static_cast<std::int64_t>(std::llround(1e9 / servo_rate_hz)))),
      slots_(kSlots, 0.0) {}

std::shared_ptr<DcLink> DcLink::named(const std::string& name) {
  static std::mutex m;
  static std::map<std::string, std::weak_ptr<DcLink>> links;
  const std::lock_guard<std::mutex> lock(m);
  std::shared_ptr<DcLink> l = links[name].lock();
  if (!l) {
    l = std::make_shared<DcLink>(name);
    links[name] = l;
  }
  return l;
}

std::size_t DcLink::join() {
  const std::lock_guard<std::mutex> lock(mutex_);
  latest_.push_back(-1);
  return latest_.size() - 1;
}

std::int64_t DcLink::slot_of(TimePoint at) const noexcept {
  return at.time_since_epoch().count() / step_ns_;  // steady_clock counts nanoseconds here
}

void DcLink::add(std::size_t member, TimePoint at, double energy_j) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (member >= latest_.size() || !std::isfinite(energy_j)) return;
  std::int64_t slot = slot_of(at);
  if (newest_ < 0) settled_ = slot - 1;                             // the first step: nothing before it
  if (slot <= settled_) slot = settled_ + 1;                        // a late step goes to the first open slot
  if (slot - settled_ >= kSlots) settle_locked(slot - kSlots + 1);  // the ring is full: the oldest go
  slots_[static_cast<std::size_t>(slot % kSlots)] += energy_j;
  latest_[member] = std::max(latest_[member], slot);
  newest_ = std::max(newest_, slot);
  settle_ready_locked();
}

// Every slot that all members have passed; a member more than a second behind the newest (not
// stepping: no SYNC, or not booted) is not waited for.
void DcLink::settle_ready_locked() {
  const std::int64_t horizon = newest_ - kSlots / 2;
  std::int64_t through = newest_;
  for (const std::int64_t l : latest_) {
    if (l >= horizon) through = std::min(through, l - 1);  // its own newest slot may still grow
  }
  if (through > settled_) settle_locked(through);
}

void DcLink::settle_locked(std::int64_t through) {
  for (std::int64_t s = settled_ + 1; s <= through; ++s) {
    double& e = slots_[static_cast<std::size_t>(s % kSlots)];
    if (e > 0.0) {
      totals_.drawn_j += e;
      totals_.battery_j += e / motoring_;
    } else if (e < 0.0) {
      if (brake_resistor_) {
        totals_.burnt_j -= e;
      } else {
        totals_.returned_j -= regen_ * e;
        totals_.battery_j += regen_ * e;
      }
    }
    e = 0.0;
  }
  settled_ = through;
}

DcLinkTotals DcLink::totals() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return totals_;
}
void DcLink::set_regen_efficiency(double e) {
  const std::lock_guard<std::mutex> lock(mutex_);
  regen_ = e;
}
void DcLink::set_motoring_efficiency(double e) {
  const std::lock_guard<std::mutex> lock(mutex_);
  motoring_ = e;
}
void DcLink::set_brake_resistor(bool on) {
  const std::lock_guard<std::mutex> lock(mutex_);
  brake_resistor_ = on;
}
double DcLink::regen_efficiency() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return regen_;
}
double DcLink::motoring_efficiency() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return motoring_;
}
bool DcLink::brake_resistor() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return brake_resistor_;
}
std::size_t DcLink::members() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return latest_.size();
}

}  // namespace joule::vdrive
