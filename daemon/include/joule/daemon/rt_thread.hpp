// SPDX-License-Identifier: Apache-2.0
#pragma once
// The thread that runs every bus's cycle (one Machine): SCHED_FIFO at the configured priority where permitted (else a
// warning and normal scheduling), pinned to a CPU when asked, woken at absolute deadlines by
// clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) on a fixed grid origin + k·period. Memory is
// locked (mlockall) before the thread starts.
//
// With a kernel SYNC (canopen::KernelSync) the thread starts it, steers its timer onto the grid
// (sync_steering.hpp) and runs each cycle `phase` after the SYNC: the TPDOs of that SYNC are in,
// and the RPDOs reach the drives before the next; when the kernel's timer lags behind the grid,
// the cycle waits for the SYNC instead, one cycle per SYNC. A cycle that wakes after the next
// SYNC is counted late. Without one, the cycle sends the SYNC itself at the grid's instants, and a late
// cycle runs at once so that the SYNC keeps its mean rate. Either way a thread more than two
// periods behind skips to the next instant of the grid (the skipped periods are counted): it
// never makes them up in a burst.
//
// Each bus is a lane on the same grid (one origin; its own period and, with a kernel SYNC, its
// own phase and steering): the thread sleeps until the earliest lane is due and steps every lane
// that is due then, so that buses with the same period run in the same wake-up and a move's
// start_at, compared with each lane's grid instant, starts them in the same period.

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "joule/canopen/kernel_sync.hpp"
#include "joule/daemon/machine.hpp"

namespace joule::daemon {

// One bus's SYNC, as the thread drives it.
struct RealtimeLane {
  canopen::KernelSync* kernel_sync = nullptr;  // with a kernel SYNC (the bus's cycle must be set up for it)
  std::chrono::nanoseconds phase{0};           // kernel SYNC: how long after each SYNC the cycle runs
  std::uint8_t sync_counter = 0;
};

struct RealtimeOptions {
  int priority = 80;  // SCHED_FIFO 1..99; 0: normal scheduling
  int cpu = -1;       // -1: any
  bool lock_memory = true;
  std::vector<RealtimeLane> lanes;  // one per bus of the machine (missing: the cycle sends its SYNC)
};

class RealtimeThread {
 public:
  // Starts the thread; what could not be had (priority, memory lock, CPU) is in warnings().
  RealtimeThread(Machine& machine, const RealtimeOptions& options);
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

  Machine& machine_;
  RealtimeOptions options_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{true};
  std::vector<std::string> warnings_;
  bool realtime_ = false;
  std::thread thread_;
};

}  // namespace joule::daemon
