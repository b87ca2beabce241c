// SPDX-License-Identifier: Apache-2.0
#pragma once
// SYNC produced by the kernel: a CAN_BCM cyclic transmission on one interface, so that the SYNC
// keeps the kernel's timer whatever user space does, and stops when the socket closes (jouled
// exits or dies). With a counter overflow of 2..240 the job cycles through SYNC frames carrying
// the counter 1..overflow (CiA 301 0x1019), one per period.
//
// The kernel re-arms the job relative to when its timer ran, so its mean period is the interval
// plus the timer's mean latency; set_interval() lets a steering loop (daemon/sync_steering) hold
// the SYNC on an absolute schedule. The interval has the kernel's microsecond resolution.

#include <chrono>
#include <cstdint>
#include <string>
#include <system_error>

namespace joule::canopen {

class KernelSync {
 public:
  // Opens and connects a CAN_BCM socket. Throws std::system_error with what to do when the kernel
  // has no CAN_BCM (the can-bcm module) or the interface does not exist.
  explicit KernelSync(const std::string& interface);
  ~KernelSync();
  KernelSync(const KernelSync&) = delete;
  KernelSync& operator=(const KernelSync&) = delete;

  // Starts (or restarts) the SYNC: the first at once, then every `interval`.
  std::error_code start(std::chrono::microseconds interval, std::uint8_t counter_overflow) noexcept;
  // A new interval from the next SYNC on; the counter sequence and the timer run on.
  std::error_code set_interval(std::chrono::microseconds interval) noexcept;
  // Deletes the job: no further SYNC.
  std::error_code stop() noexcept;

  std::chrono::microseconds interval() const noexcept { return interval_; }
  bool running() const noexcept { return running_; }

 private:
  std::error_code setup(std::uint32_t flags) noexcept;

  int fd_ = -1;
  std::chrono::microseconds interval_{0};
  std::uint8_t overflow_ = 0;
  bool running_ = false;
};

}  // namespace joule::canopen
