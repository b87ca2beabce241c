// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/enabler.hpp"
#include "joule/canopen/hex.hpp"

#include <cstdio>

namespace joule::drives {

std::string describe(const EnableFailure& f, std::chrono::milliseconds timeout) {
  const std::string code = f.error_code != 0 ? " (error code " + canopen::hex16(f.error_code) + ")" : "";
  if (f.two_sources) return "two nodes still answer on the drive's COB-ID; give each node its own id";
  if (f.quick_stop) return "the drive still brakes from a quick stop; enable it once it rests";
  if (f.fault && !f.timed_out) return std::string("Fault not cleared by fault reset") + code;
  return "timed out in state " + std::string(to_string(f.state)) + " after " + std::to_string(timeout.count()) + " ms" +
         (f.fault ? " with a fault" : "") + code;
}

void Enabler::start(TimePoint now) noexcept {
  status_ = EnableStatus::kInProgress;
  since_ = now;
  resets_used_ = 0;
  reset_edge_low_ = false;
  reset_pending_ = false;
  const std::uint16_t code = failure_.error_code;
  failure_ = {};
  failure_.error_code = code;
}

std::uint16_t Enabler::step(std::uint16_t statusword, TimePoint now) noexcept {
  const State s = decode_state(statusword);
  if (s != state_) {
    state_ = s;
    since_ = now;
  }
  if (status_ != EnableStatus::kInProgress) {
    if (status_ == EnableStatus::kEnabled && s != State::kOperationEnabled) status_ = EnableStatus::kIdle;
    // A drive that quick-stops by itself finishes its stop: disabling its voltage would let it coast.
    if (s == State::kQuickStopActive) return static_cast<std::uint16_t>(Command::kQuickStop);
    return static_cast<std::uint16_t>(s == State::kOperationEnabled ? Command::kEnableOperation
                                                                    : Command::kDisableVoltage);
  }
  if (s == State::kOperationEnabled) {
    status_ = EnableStatus::kEnabled;
    return static_cast<std::uint16_t>(Command::kEnableOperation);
  }
  if (now - since_ > config_.state_timeout) {
    status_ = EnableStatus::kFailed;
    failure_.state = s;
    failure_.timed_out = true;
    failure_.fault = s == State::kFault || s == State::kFaultReactionActive;
    return static_cast<std::uint16_t>(Command::kDisableVoltage);
  }
  if (s == State::kFault) {
    const auto reset = static_cast<std::uint16_t>(Command::kFaultReset);
    if (reset_pending_) {
      if (now - reset_at_ < config_.fault_reset_wait) return reset;  // hold bit 7 high
      reset_pending_ = false;
    }
    if (resets_used_ >= config_.fault_resets) {
      status_ = EnableStatus::kFailed;
      failure_.state = s;
      failure_.fault = true;
      return static_cast<std::uint16_t>(Command::kDisableVoltage);
    }
    if (!reset_edge_low_) {  // bit 7 low for one cycle, then the rising edge
      reset_edge_low_ = true;
      return static_cast<std::uint16_t>(Command::kDisableVoltage);
    }
    ++resets_used_;
    reset_edge_low_ = false;
    reset_pending_ = true;
    reset_at_ = now;
    since_ = now;  // each reset gets the full time to act
    return reset;
  }
  reset_pending_ = false;
  reset_edge_low_ = false;
  const auto command = command_towards_enabled(s);
  return static_cast<std::uint16_t>(command ? *command : Command::kDisableVoltage);
}

}  // namespace joule::drives
