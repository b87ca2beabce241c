// SPDX-License-Identifier: Apache-2.0
// The kernel SYNC's steering against a model of the kernel's timer: each SYNC goes out when the
// timer runs, `latency` after it expired, and the timer is re-armed from then by the interval in
// force (the one the steering returned a SYNC earlier, as the RT thread applies it after the
// SYNC's cycle). Latencies are drawn from a seeded heavy-tailed distribution.
#include "joule/daemon/sync_steering.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

namespace joule::daemon {
namespace {

using std::chrono::microseconds;
using std::chrono::nanoseconds;

struct SyncRun {
  double mean_period_ns = 0;
  double worst_period_error_ns = 0;
  double p99_period_error_ns = 0;
  std::int64_t worst_phase_ns = 0;
};

// `steer`: false runs the plain kernel job at the configured interval.
SyncRun simulate(nanoseconds period, double mean_latency_us, std::uint32_t seed, bool steer, int syncs = 20000) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> latency(1.0 / mean_latency_us);
  std::uniform_real_distribution<double> u(0, 1);
  const std::int64_t origin = 1'000'000'000;
  SyncSteering steering(period, nanoseconds{origin});
  std::int64_t pending_ns = period.count();  // the interval the timer has when it next runs
  std::int64_t expiry = origin;
  std::vector<std::int64_t> times;
  for (int k = 0; k < syncs; ++k) {
    double lat_us = latency(rng);
    if (u(rng) < 0.002) lat_us += 3000.0 * u(rng);  // the odd spike of several ms
    const std::int64_t fired = expiry + static_cast<std::int64_t>(lat_us * 1000.0);
    times.push_back(fired);
    expiry = fired + pending_ns;
    if (steer)
      pending_ns =
          std::chrono::duration_cast<nanoseconds>(steering.observe(static_cast<std::uint64_t>(k), nanoseconds{fired}))
              .count();
  }
  SyncRun r;
  r.mean_period_ns = static_cast<double>(times.back() - times.front()) / static_cast<double>(times.size() - 1);
  std::vector<double> errors;
  for (std::size_t i = 1; i < times.size(); ++i)
    errors.push_back(std::abs(static_cast<double>(times[i] - times[i - 1] - period.count())));
  std::sort(errors.begin(), errors.end());
  r.worst_period_error_ns = errors.back();
  r.p99_period_error_ns = errors[errors.size() * 99 / 100];
  r.worst_phase_ns = steering.stats().worst_phase_ns;
  return r;
}

TEST(SyncSteering, HoldsTheMeanPeriodWhereThePlainKernelTimerDrifts) {
  for (const auto period : {microseconds{1000}, microseconds{2000}, microseconds{10000}}) {
    for (const double latency_us : {5.0, 60.0, 150.0}) {
      const std::uint32_t seed =
          20261215U + static_cast<std::uint32_t>(period.count()) + static_cast<std::uint32_t>(latency_us);
      std::printf("period %lld us, mean latency %.0f us, seed %u\n", static_cast<long long>(period.count()), latency_us,
                  seed);
      const SyncRun plain = simulate(period, latency_us, seed, false);
      const SyncRun steered = simulate(period, latency_us, seed, true);
      const double p = static_cast<double>(nanoseconds{period}.count());
      // The plain job is late by its mean latency every period (the spikes add 0.002 × 1.5 ms).
      const double mean_latency_ns = latency_us * 1000.0 + 0.002 * 1.5e6;
      EXPECT_NEAR(plain.mean_period_ns - p, mean_latency_ns, 0.2 * mean_latency_ns);
      EXPECT_LT(std::abs(steered.mean_period_ns - p) / p, 1e-3) << "steered mean " << steered.mean_period_ns;
      std::printf("  plain mean %.1f us p99 %.1f us; steered mean %.3f us p99 %.1f us worst phase %.0f us\n",
                  plain.mean_period_ns / 1e3, plain.p99_period_error_ns / 1e3, steered.mean_period_ns / 1e3,
                  steered.p99_period_error_ns / 1e3, static_cast<double>(steered.worst_phase_ns) / 1e3);
      // What a drive sees from one SYNC to the next is no worse than from the plain job.
      EXPECT_LE(steered.p99_period_error_ns, 1.2 * plain.p99_period_error_ns + 2000.0);
      // The phase stays bounded (a spike or two, repaid), where the plain job drifts by its mean
      // latency every period (20 000 of them here: seconds).
      EXPECT_LT(steered.worst_phase_ns, 30'000'000) << "worst phase " << steered.worst_phase_ns;
    }
  }
}

TEST(SyncSteering, ReindexesALostSyncInsteadOfChasingIt) {
  const nanoseconds period{microseconds{2000}};
  SyncSteering s(period, nanoseconds{0});
  for (std::uint64_t k = 0; k < 100; ++k) s.observe(k, k * period);
  // SYNC 100 was lost from the receive queue: the next one heard is number 100 by count but
  // belongs to slot 101.
  const auto interval = s.observe(100, 101 * period, true);
  EXPECT_EQ(s.stats().reindexed, 1U);
  EXPECT_EQ(s.stats().last_phase_ns, 0);
  EXPECT_EQ(interval, microseconds{2000});
  // Without a loss a SYNC that late is just late: the steering pulls it back, never re-indexes.
  s.observe(101, 103 * period + nanoseconds{900'000});
  EXPECT_EQ(s.stats().reindexed, 1U);
  EXPECT_GT(s.stats().last_phase_ns, 0);
}

TEST(SyncSteering, IntervalStaysWithinAQuarterOfThePeriod) {
  const nanoseconds period{microseconds{2000}};
  SyncSteering s(period, nanoseconds{0});
  // A SYNC 0.49 periods late again and again: the steering pulls, never below 3/4 of the period
  // (the cycle's foreign-SYNC check relies on it).
  for (std::uint64_t k = 0; k < 1000; ++k) {
    const auto i = s.observe(k, k * period + nanoseconds{980'000});
    EXPECT_GE(i, microseconds{1500});
    EXPECT_LE(i, microseconds{2500});
  }
}

}  // namespace
}  // namespace joule::daemon
