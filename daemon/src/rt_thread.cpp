#include "joule/daemon/rt_thread.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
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

RealtimeThread::RealtimeThread(Cycle& cycle, const RealtimeOptions& o) : cycle_(cycle), options_(o) {
  if ((o.kernel_sync != nullptr) != cycle.kernel_sync()) {
    throw std::invalid_argument("the cycle and the real-time thread disagree on who sends the SYNC");
  }
  if (o.kernel_sync != nullptr && (o.phase <= std::chrono::nanoseconds::zero() || o.phase >= cycle.period())) {
    throw std::invalid_argument("the cycle's phase after the SYNC must be inside the period");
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

void RealtimeThread::run() noexcept {
  const std::int64_t period = cycle_.period().count();
  canopen::KernelSync* kernel = options_.kernel_sync;
  std::int64_t origin = monotonic_ns() + period;  // the grid: instant k is origin + k·period
  std::optional<SyncSteering> steering;
  if (kernel != nullptr) {
    origin = monotonic_ns();
    const auto interval = std::chrono::microseconds{period / 1000};
    if (!kernel->start(interval, options_.sync_counter))
      steering.emplace(cycle_.period(), std::chrono::nanoseconds{origin});
  }
  const std::int64_t offset = kernel != nullptr ? options_.phase.count() : 0;
  std::uint64_t k = kernel != nullptr ? 0 : 1;
  std::uint64_t seen_syncs = 0;
  std::int64_t last_sync = 0;  // the last SYNC heard, on the monotonic clock
  // Between two cycles the thread always sleeps a little, even when it is behind: an overloaded
  // cycle at SCHED_FIFO must not starve the worker (signals, clients, the watchdog).
  const std::int64_t min_gap = std::min<std::int64_t>(period / 10, 200'000);
  std::int64_t done = 0;
  while (!stop_.load(std::memory_order_acquire) && !cycle_.shutdown_complete()) {
    // On the grid, or after the SYNC that is due next when the kernel's timer lags behind the
    // grid (the steering pulls it back): one cycle per SYNC either way.
    const std::int64_t due = std::max({origin + static_cast<std::int64_t>(k) * period + offset,
                                       last_sync > 0 ? last_sync + period + offset : 0, done > 0 ? done + min_gap : 0});
    const timespec deadline = from_ns(due);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) == EINTR) {}
    const std::int64_t woke = monotonic_ns();
    cycle_.step(std::chrono::steady_clock::time_point{std::chrono::nanoseconds{woke}});
    done = monotonic_ns();
    if (steering) {
      // The SYNCs heard since the last cycle: the newest one's time, on the monotonic clock.
      const Cycle::OwnSync s = cycle_.own_sync();
      if (s.count > seen_syncs && s.at != canopen::Timestamp{}) {
        seen_syncs = s.count;
        const std::int64_t at = s.at.time_since_epoch().count() - (realtime_ns() - monotonic_ns());
        last_sync = at;
        const auto interval = steering->observe(s.count - 1, std::chrono::nanoseconds{at});
        (void)kernel->set_interval(interval);  // a failure leaves the last interval: counted in the phase
        const SteeringStats& st = steering->stats();
        cycle_.record_steering(st.last_phase_ns, st.worst_phase_ns, st.interval_us, st.latency_estimate_ns);
      }
    }
    // Late with a kernel SYNC: the next SYNC went before the RPDOs.
    const bool late = kernel != nullptr && done > due - offset + period;
    // More than two periods behind: on to the next instant of the grid, the missed ones counted.
    std::uint64_t next = k + 1;
    std::uint64_t skipped = 0;
    const std::int64_t behind =
        done - std::max(origin + static_cast<std::int64_t>(next) * period + offset, due + period);
    if (behind > 2 * period) {
      skipped = static_cast<std::uint64_t>(behind / period);
      next += skipped;
    }
    cycle_.record_timing(std::chrono::nanoseconds{woke - due}, std::chrono::nanoseconds{done - woke}, late, skipped);
    k = next;
  }
  if (kernel != nullptr) (void)kernel->stop();
  running_.store(false, std::memory_order_release);
}

}  // namespace joule::daemon
