// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/sync_steering.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace joule::daemon {
namespace {

// How fast L follows the measured latency (per SYNC), and the pull on the phase, at most 5 % of
// the period or the usual latency per SYNC.
constexpr double kAlpha = 0.01;
constexpr double kKp = 0.02;
constexpr double kKi = 3e-5;       // the phase's slow correction of L (its samples are clipped, so biased)
constexpr double kMaxPull = 0.05;  // of the period, per SYNC

}  // namespace

SyncSteering::SyncSteering(Ns period, Ns origin) noexcept : period_(period), origin_(origin) {
  stats_.interval_us = period.count() / 1000;
  returned_ns_.fill(period.count());
}

std::chrono::microseconds SyncSteering::observe(std::uint64_t index, Ns at, bool lost) noexcept {
  const std::int64_t t = period_.count();
  std::int64_t e = (at - due(index)).count();
  // The kernel job neither skips nor bursts, so the count is the truth unless the queue lost a
  // SYNC: then one more than half a period late belongs to a later slot.
  if (lost && e > t / 2) {
    const std::int64_t slots = (e + t / 2) / t;
    offset_ += slots;
    e -= slots * t;
    ++stats_.reindexed;
  }
  const std::int64_t since = at.count() - last_at_ns_;
  if (stats_.observed > 0 && index == last_index_ + 1 && !lost) {
    // A spike far above the usual latency does not enter L (it would shorten the next hundred
    // intervals by a part of itself); the pull on the phase repays it, gently.
    const double cap = std::min(static_cast<double>(t), 4.0 * latency_ns_ + 20'000.0);
    const double latency = std::clamp(static_cast<double>(since - returned_ns_[0]), 0.0, cap);
    // A running mean for the first hundred, then exponential.
    const double alpha = std::max(kAlpha, 1.0 / static_cast<double>(stats_.observed));
    latency_ns_ += alpha * (latency - latency_ns_);
  }
  latency_ns_ = std::clamp(latency_ns_ + kKi * static_cast<double>(e), 0.0, 0.25 * static_cast<double>(t));
  last_at_ns_ = at.count();
  last_index_ = index;
  ++stats_.observed;
  stats_.last_phase_ns = e;
  if (at - origin_ > std::chrono::seconds{1})
    stats_.worst_phase_ns = std::max<std::int64_t>(stats_.worst_phase_ns, std::llabs(e));
  stats_.latency_estimate_ns = static_cast<std::int64_t>(latency_ns_);
  // The pull moves an interval by no more than the usual latency (a drive sees that jitter
  // anyway), and never by more than 5 % of the period.
  const double max_pull = std::min(kMaxPull * static_cast<double>(t), std::max(2'000.0, latency_ns_));
  const double pull = std::clamp(kKp * static_cast<double>(e), -max_pull, max_pull);
  const double wanted_us = (static_cast<double>(t) - latency_ns_ - pull) / 1000.0 + carry_us_;
  // Within a quarter of the period: the cycle's check for another SYNC producer relies on it.
  const double bounded =
      std::clamp(wanted_us, 0.75 * static_cast<double>(t) / 1000.0, 1.25 * static_cast<double>(t) / 1000.0);
  const double whole = std::max(1.0, std::round(bounded));
  carry_us_ = std::clamp(bounded - whole, -1.0, 1.0);
  stats_.interval_us = static_cast<std::int64_t>(whole);
  returned_ns_[0] = returned_ns_[1];
  returned_ns_[1] = stats_.interval_us * 1000;
  return std::chrono::microseconds{stats_.interval_us};
}

}  // namespace joule::daemon
