#pragma once
// The thread that runs the cycle: SCHED_FIFO at the configured priority where permitted (else a
// warning and normal scheduling), pinned to a CPU when asked, woken at absolute deadlines by
// clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME). A cycle that wakes a period or more late is
// counted as an overrun and the schedule moves on from now: late cycles are never made up in a
// burst. Memory is locked (mlockall) before the thread starts.

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "joule/daemon/cycle.hpp"

namespace joule::daemon {

struct RealtimeOptions {
  int priority = 80;  // SCHED_FIFO 1..99; 0: normal scheduling
  int cpu = -1;       // -1: any
  bool lock_memory = true;
};

class RealtimeThread {
 public:
  // Starts the thread; what could not be had (priority, memory lock, CPU) is in warnings().
  RealtimeThread(Cycle& cycle, const RealtimeOptions& options);
  ~RealtimeThread();
  RealtimeThread(const RealtimeThread&) = delete;
  RealtimeThread& operator=(const RealtimeThread&) = delete;

  // Asks the thread to end after its current cycle and waits for it.
  void stop();
  bool running() const noexcept { return running_.load(std::memory_order_acquire); }
  const std::vector<std::string>& warnings() const noexcept { return warnings_; }
  bool realtime() const noexcept { return realtime_; }

 private:
  void run() noexcept;

  Cycle& cycle_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{true};
  std::vector<std::string> warnings_;
  bool realtime_ = false;
  std::thread thread_;
};

}  // namespace joule::daemon
