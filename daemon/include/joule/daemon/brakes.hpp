// SPDX-License-Identifier: Apache-2.0
#pragma once
// Holding brakes (a vertical axis must never drop): the sequences around Operation Enabled.
// After the drive is enabled, jouled releases the brake (0x60FE:01 bit 0 cleared, where jouled
// switches it) and moves the axis only after release_delay. A disable, or jouled's stop, first
// brings the axis to rest (the cycle's stop ramp, then it holds), engages the brake (bit 0 set;
// a drive that switches its brake does so itself) and keeps the motor held for engage_delay
// before the drive is disabled. jouled's stop (kShutdown) waits for the brakes, within a bound.
// Worker thread only; the cycle, the SDO queue and the log are its ports.

#include <chrono>
#include <string>
#include <string_view>
#include <vector>

#include "joule/config/config.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon {

class BrakeSequencer {
 public:
  using Clock = std::chrono::steady_clock;
  enum class Phase : std::uint8_t { kEngaged, kReleasing, kReleased, kStopping, kEngaging };

  BrakeSequencer(const config::Config& config, CommandSink& cycle, SdoWriter& sdo, Logger& log);

  bool has_brake(std::size_t axis) const noexcept;
  // Those of `axes` that have a brake.
  AxisMask braked(AxisMask axes) const noexcept;
  // Why the axis may not move yet (its brake is not released), or empty.
  std::string refusal(std::size_t axis) const;
  Phase phase(std::size_t axis) const noexcept { return brakes_[axis].phase; }
  static std::string_view to_string(Phase phase) noexcept;

  // The brake axes of `axes` come to rest, engage their brakes, then are disabled. Throws
  // std::runtime_error when the cycle's queue is full (nothing changed).
  void stop_then_disable(AxisMask axes, const Status& status);
  // jouled's stop: every brake axis comes to rest and engages; the cycle's kShutdown follows
  // when they have, or by the returned deadline at the latest.
  Clock::time_point begin_shutdown(const Status& status, Clock::time_point now);
  // Once a pass of the worker loop.
  void update(const Status& status, Clock::time_point now);
  // A brake write (tag kReleaseTag or kEngageTag) ended. The release and engage delays count
  // from here, when the drive has switched its output, not from when the write was queued: a
  // slow bus keeps a move waiting and the axis powered, never the other way round.
  void written(const SdoCompletion& done, Clock::time_point now);
  // A stop ramp or an engage delay is running.
  bool busy() const noexcept;
  // The cycle has taken jouled's kShutdown.
  bool shutdown_sent() const noexcept { return shutdown_ && !shutdown_pending_; }

  static constexpr std::uint32_t kReleaseTag = 0, kEngageTag = 1;

 private:
  struct Brake {
    Phase phase = Phase::kEngaged;
    Clock::time_point until{};
    // Its disable went to the cycle: until the status shows it disabled, an enabled status is
    // the old one, not a new enable to release the brake for.
    bool disabling = false;
    // Its brake write is on the way: the delay starts once the drive has confirmed it.
    bool awaiting = false;
  };
  // Queues the brake output write; false when jouled does not switch this brake or could not
  // queue the write (then the delay runs from now).
  bool write(std::size_t axis, bool engage);
  const std::string& name(std::size_t axis) const { return config_.axes[axis].name; }

  const config::Config& config_;
  CommandSink& cycle_;
  SdoWriter& sdo_;
  Logger& log_;
  std::vector<Brake> brakes_;
  bool shutdown_ = false;          // jouled stops: nothing is released any more
  bool shutdown_pending_ = false;  // kShutdown waits for the brakes
  Clock::time_point deadline_{};
};

}  // namespace joule::daemon
