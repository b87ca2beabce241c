// SPDX-License-Identifier: Apache-2.0
#pragma once
// Holds a kernel-timed SYNC (canopen::KernelSync) on an absolute schedule. The kernel re-arms its
// timer from when the timer ran, so each SYNC is late by the timer's latency and the late
// amounts add up: the mean period is the interval plus the mean latency (2.1 to 2.3 ms for a
// 2 ms SYNC in user-mode-linux). From each SYNC's reception time the steering learns the timer's
// latency (each SYNC's time since the last, less the interval that was in force) and shortens
// the interval by its running mean L; a weak pull on the phase against the grid
// origin + k·period, at most the usual latency per SYNC, keeps the phase bounded, and the phase
// slowly corrects L's bias (its samples are clipped against spikes):
//   interval = period − L − clamp(kp·e),   L ← L + α·(sample − L) + ki·e
// A latency spike raises L for a while, and the SYNCs that follow repay it: the mean period is
// the configured one, while no interval moves by more than a small part of a spike. Pure
// arithmetic (no clocks, no I/O): the real-time thread feeds it reception times on
// CLOCK_MONOTONIC after each SYNC and applies what it returns before the next.

#include <array>
#include <chrono>
#include <cstdint>

namespace joule::daemon {

struct SteeringStats {
  std::uint64_t observed = 0;   // SYNCs whose time was fed in
  std::uint64_t reindexed = 0;  // SYNCs that were off the grid by more than half a period
  std::int64_t last_phase_ns = 0;
  std::int64_t worst_phase_ns = 0;  // largest |phase error| after the first second
  std::int64_t latency_estimate_ns = 0;
  std::int64_t interval_us = 0;  // what the kernel timer is set to now
};

class SyncSteering {
 public:
  using Ns = std::chrono::nanoseconds;

  // `origin`: when the first SYNC went out (SYNC k is due at origin + k·period).
  SyncSteering(Ns period, Ns origin) noexcept;

  // SYNC number `index` (0 for the first) was received at `at`; returns the interval the kernel
  // timer should have from now on (microseconds, its resolution). `lost`: the receive queue
  // dropped frames since the last call, so a SYNC may be missing from the count.
  std::chrono::microseconds observe(std::uint64_t index, Ns at, bool lost = false) noexcept;

  Ns period() const noexcept { return period_; }
  Ns due(std::uint64_t index) const noexcept {
    return origin_ + (static_cast<std::int64_t>(index) + offset_) * period_;
  }
  const SteeringStats& stats() const noexcept { return stats_; }

 private:
  Ns period_;
  Ns origin_;
  std::int64_t offset_ = 0;  // grid slots skipped (a SYNC lost from the receive queue)
  double latency_ns_ = 0.0;  // L
  std::int64_t last_at_ns_ = 0;
  std::uint64_t last_index_ = 0;
  // What observe() returned for the last two SYNCs: the older one was in force from the last
  // SYNC to this one (the kernel re-arms with the interval it has when the timer runs).
  std::array<std::int64_t, 2> returned_ns_{};
  double carry_us_ = 0.0;  // the interval's sub-microsecond part, carried so that its mean is exact
  SteeringStats stats_{};
};

}  // namespace joule::daemon
