// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/rt_thread.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <limits>
#include <optional>
#include <stdexcept>

#include "joule/daemon/sync_steering.hpp"

namespace joule::daemon {
namespace {

std::int64_t to_ns(const timespec& t) noexcept {
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}
timespec from_ns(std::int64_t ns) noexcept {
  timespec t{};
  t.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  t.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  return t;
}
std::int64_t monotonic_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return to_ns(t);
}
std::int64_t realtime_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_REALTIME, &t);
  return to_ns(t);
}

}  // namespace

RealtimeThread::RealtimeThread(Machine& machine, const RealtimeOptions& o) : machine_(machine), options_(o) {
  options_.lanes.resize(machine.bus_count());
  for (std::size_t b = 0; b < machine.bus_count(); ++b) {
    const RealtimeLane& lane = options_.lanes[b];
    Cycle& cycle = machine.cycle(b);
    if ((lane.kernel_sync != nullptr) != cycle.kernel_sync()) {
      throw std::invalid_argument("the cycle and the real-time thread disagree on who sends the SYNC");
    }
    if (lane.kernel_sync != nullptr &&
        (lane.phase <= std::chrono::nanoseconds::zero() || lane.phase >= cycle.period())) {
      throw std::invalid_argument("the cycle's phase after the SYNC must be inside the period");
    }
  }
  if (o.lock_memory && mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    warnings_.push_back(std::string("mlockall failed (") + std::strerror(errno) +
                        "): memory may be paged out under pressure; raise LimitMEMLOCK (the unit sets infinity)");
  }
  thread_ = std::thread([this] { run(); });
  if (o.priority > 0) {
    sched_param p{};
    p.sched_priority = o.priority;
    if (const int e = pthread_setschedparam(thread_.native_handle(), SCHED_FIFO, &p); e != 0) {
      warnings_.push_back("SCHED_FIFO priority " + std::to_string(o.priority) + " not permitted (" + std::strerror(e) +
                          "): the cycle runs at normal priority and its latency is not bounded; give jouled "
                          "CAP_SYS_NICE or LimitRTPRIO (the unit does)");
    } else {
      realtime_ = true;
    }
  }
  if (o.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(o.cpu), &set);
    if (const int e = pthread_setaffinity_np(thread_.native_handle(), sizeof set, &set); e != 0) {
      warnings_.push_back("cannot pin the cycle to CPU " + std::to_string(o.cpu) + " (" + std::strerror(e) + ")");
    }
  }
  pthread_setname_np(thread_.native_handle(), "jouled-rt");
}

RealtimeThread::~RealtimeThread() { stop(); }

void RealtimeThread::stop() {
  stop_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

namespace {

// One bus's cycle on the thread's grid.
struct LaneState {
  Cycle* cycle = nullptr;
  canopen::KernelSync* kernel = nullptr;
  std::int64_t period = 0;
  std::int64_t offset = 0;  // kernel SYNC: the phase after the SYNC
  std::uint64_t k = 0;      // the next instant of the grid: origin + k·period
  std::optional<SyncSteering> steering;
  std::uint64_t seen_syncs = 0;
  std::int64_t last_sync = 0;  // the last SYNC heard, on the monotonic clock
  std::int64_t done = 0;
  std::int64_t min_gap = 0;
  std::int64_t due = 0;
};

}  // namespace

void RealtimeThread::run() noexcept {
  // Every lane's grid has the same origin, so that lanes of equal period have the same instants.
  const std::int64_t origin = monotonic_ns();
  std::array<LaneState, config::kMaxBuses> lanes{};
  const std::size_t count = std::min(machine_.bus_count(), lanes.size());
  for (std::size_t b = 0; b < count; ++b) {
    LaneState& l = lanes[b];
    l.cycle = &machine_.cycle(b);
    l.kernel = options_.lanes[b].kernel_sync;
    l.period = l.cycle->period().count();
    if (l.kernel != nullptr) {
      const auto interval = std::chrono::microseconds{l.period / 1000};
      if (!l.kernel->start(interval, options_.lanes[b].sync_counter))
        l.steering.emplace(l.cycle->period(), std::chrono::nanoseconds{origin});
      l.offset = options_.lanes[b].phase.count();
      l.k = 0;
    } else {
      l.k = 1;  // the cycle sends the SYNC: the first at the grid's next instant
    }
    // Between two cycles the thread always sleeps a little, even when it is behind: an overloaded
    // cycle at SCHED_FIFO must not starve the worker (signals, clients, the watchdog).
    l.min_gap = std::min<std::int64_t>(l.period / 10, 200'000);
  }
  auto grid = [&](const LaneState& l, std::uint64_t k) { return origin + static_cast<std::int64_t>(k) * l.period; };
  while (!stop_.load(std::memory_order_acquire) && !machine_.shutdown_complete()) {
    // On the grid, or after the SYNC that is due next when the kernel's timer lags behind the
    // grid (the steering pulls it back): one cycle per SYNC either way.
    std::int64_t earliest = std::numeric_limits<std::int64_t>::max();
    for (std::size_t b = 0; b < count; ++b) {
      LaneState& l = lanes[b];
      l.due = std::max({grid(l, l.k) + l.offset, l.last_sync > 0 ? l.last_sync + l.period + l.offset : 0,
                        l.done > 0 ? l.done + l.min_gap : 0});
      earliest = std::min(earliest, l.due);
    }
    const timespec deadline = from_ns(earliest);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) == EINTR) {}
    for (std::size_t b = 0; b < count; ++b) {
      LaneState& l = lanes[b];
      const std::int64_t woke = monotonic_ns();
      if (l.due > woke) continue;  // not yet: the next wake-up
      const std::int64_t due = l.due;
      machine_.step(b, std::chrono::steady_clock::time_point{std::chrono::nanoseconds{woke}},
                    std::chrono::steady_clock::time_point{std::chrono::nanoseconds{grid(l, l.k)}});
      l.done = monotonic_ns();
      if (l.steering) {
        // The SYNCs heard since the last cycle: the newest one's time, on the monotonic clock.
        const Cycle::OwnSync s = l.cycle->own_sync();
        if (s.count > l.seen_syncs && s.at != canopen::Timestamp{}) {
          l.seen_syncs = s.count;
          const std::int64_t at = s.at.time_since_epoch().count() - (realtime_ns() - monotonic_ns());
          l.last_sync = at;
          const auto interval = l.steering->observe(s.count - 1, std::chrono::nanoseconds{at});
          (void)l.kernel->set_interval(interval);  // a failure leaves the last interval: counted in the phase
          const SteeringStats& st = l.steering->stats();
          l.cycle->record_steering(st.last_phase_ns, st.worst_phase_ns, st.interval_us, st.latency_estimate_ns);
        }
      }
      // Late with a kernel SYNC: the next SYNC went before the RPDOs.
      const bool late = l.kernel != nullptr && l.done > due - l.offset + l.period;
      // More than two periods behind: on to the next instant of the grid, the missed ones counted.
      std::uint64_t next = l.k + 1;
      std::uint64_t skipped = 0;
      const std::int64_t behind = l.done - std::max(grid(l, next) + l.offset, due + l.period);
      if (behind > 2 * l.period) {
        skipped = static_cast<std::uint64_t>(behind / l.period);
        next += skipped;
      }
      l.cycle->record_timing(std::chrono::nanoseconds{woke - due}, std::chrono::nanoseconds{l.done - woke}, late,
                             skipped);
      l.k = next;
    }
  }
  for (std::size_t b = 0; b < count; ++b) {
    if (lanes[b].kernel != nullptr) (void)lanes[b].kernel->stop();
  }
  running_.store(false, std::memory_order_release);
}

}  // namespace joule::daemon
