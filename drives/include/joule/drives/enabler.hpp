// SPDX-License-Identifier: Apache-2.0
#pragma once
// Brings a drive from any state to Operation Enabled, one controlword per cycle, or says exactly
// why it cannot: a fault that a reset does not clear (with its error code), or a state the drive
// stays in too long. Non-blocking, allocation-free, driven by the cycle's statusword.

#include <chrono>
#include <cstdint>
#include <string>

#include "joule/drives/cia402.hpp"

namespace joule::drives {

struct EnablerConfig {
  std::chrono::milliseconds state_timeout{2000};    // longest stay in one state on the way
  unsigned fault_resets = 2;                        // fault reset attempts before giving up
  std::chrono::milliseconds fault_reset_wait{200};  // how long a reset may take to clear a fault
};

enum class EnableStatus : std::uint8_t { kIdle, kInProgress, kEnabled, kFailed };

struct EnableFailure {
  State state = State::kNotReadyToSwitchOn;  // where the drive stayed
  bool timed_out = false;
  bool fault = false;
  std::uint16_t error_code = 0;  // 0x603F or the last EMCY; 0 when unknown
  bool quick_stop = false;       // refused: the drive still brakes from jouled's quick stop
  bool two_sources = false;      // refused: two nodes still answer on the drive's COB-ID
};
// "timed out in state Switched on after 2000 ms" or "Fault not cleared by 2 fault resets (error code 0x8611)";
// a turning motor's speed is the caller's to describe (it knows the units).
std::string describe(const EnableFailure& failure, std::chrono::milliseconds timeout);

class Enabler {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  explicit Enabler(const EnablerConfig& config = {}) noexcept : config_(config) {}

  void start(TimePoint now) noexcept;
  // Takes this cycle's statusword, returns the controlword to send. Outside a run it holds the
  // drive where it is (enable operation when enabled, else disable voltage).
  std::uint16_t step(std::uint16_t statusword, TimePoint now) noexcept;
  // The drive's error code, from 0x603F or an EMCY, reported in a failure.
  void set_error_code(std::uint16_t code) noexcept { failure_.error_code = code; }

  EnableStatus status() const noexcept { return status_; }
  State state() const noexcept { return state_; }
  const EnableFailure& failure() const noexcept { return failure_; }

 private:
  EnablerConfig config_;
  EnableStatus status_ = EnableStatus::kIdle;
  State state_ = State::kNotReadyToSwitchOn;
  TimePoint since_{};
  unsigned resets_used_ = 0;
  bool reset_edge_low_ = false;  // the cycle before a fault reset sends bit 7 low
  bool reset_pending_ = false;   // a reset was sent and is given time to act
  TimePoint reset_at_{};
  EnableFailure failure_{};
};

}  // namespace joule::drives
