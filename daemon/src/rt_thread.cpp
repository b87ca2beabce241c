#include "joule/daemon/rt_thread.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <cerrno>
#include <cstring>

namespace joule::daemon {
namespace {

std::int64_t to_ns(const timespec& t) noexcept { return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec; }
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

}  // namespace

RealtimeThread::RealtimeThread(Cycle& cycle, const RealtimeOptions& o) : cycle_(cycle) {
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
  std::int64_t next = monotonic_ns() + period;
  while (!stop_.load(std::memory_order_acquire) && !cycle_.shutdown_complete()) {
    const timespec deadline = from_ns(next);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) == EINTR) {
    }
    const std::int64_t woke = monotonic_ns();
    cycle_.step(std::chrono::steady_clock::time_point{std::chrono::nanoseconds{woke}});
    const std::int64_t done = monotonic_ns();
    cycle_.record_timing(std::chrono::nanoseconds{woke - next}, std::chrono::nanoseconds{done - woke});
    next += period;
    if (next <= done) next = done + period;  // overrun: counted in record_timing, never made up in a burst
  }
  running_.store(false, std::memory_order_release);
}

}  // namespace joule::daemon
