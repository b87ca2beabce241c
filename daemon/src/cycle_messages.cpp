// SPDX-License-Identifier: Apache-2.0
// The cycle's messages: names and the latency histogram (cycle_messages.hpp).

#include <algorithm>
#include <cmath>
#include <limits>

#include "joule/daemon/cycle_messages.hpp"

namespace joule::daemon {

std::string_view to_string(MoveResult result) noexcept {
  switch (result) {
    case MoveResult::kCompleted: return "completed";
    case MoveResult::kStopped: return "stopped";
    case MoveResult::kFault: return "fault";
    case MoveResult::kReplaced: return "replaced";
  }
  return "?";
}

std::string_view to_string(Reason reason) noexcept {
  switch (reason) {
    case Reason::kNone: return "";
    case Reason::kStopCommand: return "stop command";
    case Reason::kShutdown: return "daemon shutting down";
    case Reason::kDisabled: return "drive disabled";
    case Reason::kDriveFault: return "drive fault";
    case Reason::kHeartbeatLost: return "heartbeat lost";
    case Reason::kFollowingError: return "following error above the limit";
    case Reason::kPositionLimit: return "position outside the limits";
    case Reason::kCurrentLimit: return "current above the limit";
    case Reason::kFeedback: return "implausible feedback from the drive";
    case Reason::kBusDown: return "the CAN bus is down";
    case Reason::kOtherMaster: return "another master on the bus";
    case Reason::kOtherAxis: return "another axis faulted";
    case Reason::kOtherBus: return "an axis on another bus faulted";
    case Reason::kNotEnabled: return "axis not in Operation Enabled";
    case Reason::kBusy: return "axis is moving";
    case Reason::kLost: return "axis heartbeat lost";
    case Reason::kSetpointRange: return "setpoint outside the drive's range";
    case Reason::kNotHomed: return "axis not homed";
    case Reason::kHomingError: return "the drive reported a homing error";
    case Reason::kHomingTimeout: return "homing took longer than homing.timeout_ms";
    case Reason::kFeedbackLost: return "feedback lost";
    case Reason::kTwoSources: return "two nodes answer on the drive's COB-ID";
    case Reason::kPositionJump: return "the position of an enabled drive jumped";
    case Reason::kReplaced: return "replaced by a new move";
    case Reason::kInfeasible: return "the new target cannot be reached in the duration from the axis's state";
    case Reason::kVelocityTimeout: return "velocity command timed out";
    case Reason::kNotAcknowledged: return "the drive did not acknowledge the new set-point (statusword bit 12)";
  }
  return "?";
}

bool needs_quick_stop(Reason reason) noexcept {
  switch (reason) {
    case Reason::kFeedback:
    case Reason::kFeedbackLost:
    case Reason::kTwoSources:
    case Reason::kPositionJump:
    case Reason::kFollowingError:
    case Reason::kNotAcknowledged:
    case Reason::kPositionLimit: return true;
    default: return false;
  }
}

std::string_view to_string(Phase phase) noexcept {
  switch (phase) {
    case Phase::kHolding: return "holding";
    case Phase::kMoving: return "moving";
    case Phase::kSettling: return "settling";
    case Phase::kStopping: return "stopping";
    case Phase::kHoming: return "homing";
  }
  return "?";
}

std::string_view to_string(BusState state) noexcept {
  switch (state) {
    case BusState::kUp: return "up";
    case BusState::kDown: return "down";
    case BusState::kBusOff: return "bus-off";
  }
  return "?";
}

std::size_t LatencyHistogram::bin(std::int64_t ns) noexcept {
  const std::int64_t us = std::max<std::int64_t>(0, ns) / 1000;
  if (us < 200) return static_cast<std::size_t>(us);
  if (us < 2000) return 200 + static_cast<std::size_t>((us - 200) / 10);
  if (us < 20000) return 380 + static_cast<std::size_t>((us - 2000) / 100);
  return kBins - 1;
}

std::int64_t LatencyHistogram::upper_ns(std::size_t b) noexcept {
  if (b < 200) return static_cast<std::int64_t>(b + 1) * 1000;
  if (b < 380) return (200 + static_cast<std::int64_t>(b - 199) * 10) * 1000;
  if (b < kBins - 1) return (2000 + static_cast<std::int64_t>(b - 379) * 100) * 1000;
  return std::numeric_limits<std::int64_t>::max();
}

void LatencyHistogram::add(std::int64_t ns) noexcept {
  std::uint32_t& c = counts[bin(ns)];
  if (c < std::numeric_limits<std::uint32_t>::max()) ++c;
  ++total;
  sum_ns += std::max<std::int64_t>(0, ns);
}

std::int64_t LatencyHistogram::quantile_ns(double q) const noexcept {
  std::uint64_t n = 0;
  for (const std::uint32_t c : counts) n += c;
  if (n == 0) return 0;
  const auto rank = static_cast<std::uint64_t>(std::ceil(std::clamp(q, 0.0, 1.0) * static_cast<double>(n)));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < kBins; ++b) {
    seen += counts[b];
    if (seen >= std::max<std::uint64_t>(rank, 1)) return upper_ns(b);
  }
  return upper_ns(kBins - 1);
}

std::string_view to_string(SyncSource source) noexcept {
  return source == SyncSource::kKernel ? "kernel (CAN_BCM)" : "user space";
}

}  // namespace joule::daemon
