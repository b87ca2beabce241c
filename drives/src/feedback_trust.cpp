// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/feedback_trust.hpp"

#include <algorithm>
#include <cmath>

namespace joule::drives {

bool plausible_transition(State from, State to) noexcept {
  if (from == to || to == State::kFault || to == State::kFaultReactionActive) return true;
  auto rank = [](State s) {  // the enabling chain
    switch (s) {
      case State::kSwitchOnDisabled: return 1;
      case State::kReadyToSwitchOn: return 2;
      case State::kSwitchedOn: return 3;
      case State::kOperationEnabled: return 4;
      default: return 0;
    }
  };
  switch (from) {
    case State::kNotReadyToSwitchOn: return to == State::kSwitchOnDisabled;                                 // 1
    case State::kFault: return to == State::kSwitchOnDisabled;                                              // 15
    case State::kFaultReactionActive: return false;                                                         // only 14
    case State::kQuickStopActive: return to == State::kSwitchOnDisabled || to == State::kOperationEnabled;  // 12, 16
    case State::kOperationEnabled:
      if (to == State::kQuickStopActive) return true;  // 11
      [[fallthrough]];
    default: return rank(to) > 0 && rank(from) > 0;  // 2-10: forward along the chain or back down it
  }
}

bool FeedbackTrust::same_state(State a, State b) noexcept {
  auto fault = [](State s) { return s == State::kFault || s == State::kFaultReactionActive; };
  return a == b || (fault(a) && fault(b));
}

double FeedbackTrust::window() const noexcept {
  return config_.max_step * static_cast<double>(std::clamp(age_, 1U, std::max(config_.window_periods, 1U)));
}

bool FeedbackTrust::near(std::int32_t a, std::int32_t b, double limit) const noexcept {
  if (config_.max_step <= 0.0) return true;
  const auto step =
      static_cast<double>(static_cast<std::int32_t>(static_cast<std::uint32_t>(a) - static_cast<std::uint32_t>(b)));
  return std::abs(step) <= limit;
}

void FeedbackTrust::reset(bool origin_open) noexcept {
  established_ = false;
  origin_open_ = origin_open;
  if (origin_open) had_trusted_ = false;
  candidate_count_ = 0;
  candidate_state_change_ = false;
  have_jump_ = trusted_since_jump_ = false;
  has_step_ = has_previous_step_ = false;
}

void FeedbackTrust::drop_candidate() noexcept {
  candidate_count_ = 0;
  candidate_state_change_ = false;
}

void FeedbackTrust::step_from(const Sample& s) noexcept {
  const bool consecutive = established_ && sample_age_ == 1;
  has_previous_step_ = consecutive && has_step_;
  previous_step_ = last_step_;
  has_step_ = consecutive;
  last_step_ =
      consecutive
          ? static_cast<std::int32_t>(static_cast<std::uint32_t>(s.position) - static_cast<std::uint32_t>(last_sample_))
          : 0;
  last_sample_ = s.position;
  sample_age_ = 0;
}

void FeedbackTrust::accept(const Sample& s) noexcept {
  established_ = true;
  trusted_ = s;
  had_trusted_ = true;
  age_ = 0;
  trusted_since_jump_ = true;
  if (powered(s.state) && !homing_) origin_open_ = false;
}

Verdict FeedbackTrust::take(const Sample& s) noexcept {
  // Candidates confirm each other one SYNC period apart: frames of one period are one sample.
  if (candidate_count_ > 0 && candidate_age_ == 0) return Verdict::kPending;
  if (!established_) return take_untrusted(s);
  if (!near(s.position, trusted_.position, window())) return take_jump(s);
  step_from(s);
  return take_state(s);
}

// Untrusted: a chain of samples that agree with each other, period by period.
Verdict FeedbackTrust::take_untrusted(const Sample& s) noexcept {
  const double step = config_.max_step * std::clamp(candidate_age_, 1U, std::max(config_.window_periods, 1U));
  const bool agrees =
      candidate_count_ > 0 && same_state(candidate_.state, s.state) && near(s.position, candidate_.position, step);
  candidate_count_ = agrees ? candidate_count_ + 1 : 1;
  candidate_ = s;
  candidate_age_ = 0;
  if (candidate_count_ < config_.establish) return Verdict::kPending;
  // After a loss the old origin still holds: no drive can have gone further than its speed
  // allows in the time it was not heard. Samples that agree on a position beyond that are not
  // the drive's (a new origin needs a boot-up or a homing): the chain starts again.
  if (had_trusted_ && !origin_open_ && !homing_ &&
      !near(s.position, trusted_.position, config_.max_step * std::max(age_, 1U))) {
    ++counts_.far_chains;
    jump_from_ = trusted_.position;
    jump_to_ = s.position;
    drop_candidate();
    return Verdict::kRejected;
  }
  drop_candidate();
  accept(s);
  last_sample_ = s.position;
  sample_age_ = 0;
  return Verdict::kTrusted;
}

// A sample outside the window around the trusted position.
Verdict FeedbackTrust::take_jump(const Sample& s) noexcept {
  if (homing_) {
    // The drive homes: agreeing jumps are its new origin.
    const bool agrees = candidate_count_ > 0 && !candidate_state_change_ && same_state(candidate_.state, s.state) &&
                        near(s.position, candidate_.position, chain());
    candidate_count_ = agrees ? candidate_count_ + 1 : 1;
    candidate_state_change_ = false;
    candidate_ = s;
    candidate_age_ = 0;
    if (candidate_count_ < config_.establish) return Verdict::kPending;
    ++counts_.new_origins;
    jump_from_ = trusted_.position;
    jump_to_ = s.position;
    drop_candidate();
    accept(s);
    has_step_ = has_previous_step_ = false;
    last_sample_ = s.position;
    sample_age_ = 0;
    return Verdict::kTrusted;
  }
  // A drive does not jump: this sample is not its position. With the power stage off that is
  // all (a drive that truly moved is lost after the timeout, and found again from agreeing
  // samples); one that applies torque is a fault.
  if (!powered(trusted_.state)) return Verdict::kRejected;
  ++counts_.enabled_jumps;
  jump_from_ = trusted_.position;
  jump_to_ = s.position;
  if (have_jump_ && trusted_since_jump_ && near(s.position, last_jump_, chain())) ++counts_.alternations;
  have_jump_ = true;
  trusted_since_jump_ = false;
  last_jump_ = s.position;
  return Verdict::kRejected;
}

// A sample within the window: the same state is trusted; another is believed once the next
// sample shows it too (one more for a transition the state machine does not allow).
Verdict FeedbackTrust::take_state(const Sample& s) noexcept {
  if (same_state(s.state, trusted_.state)) {
    if (candidate_count_ > 0 && candidate_state_change_) {  // one frame said otherwise: garbage
      ++counts_.garbage_states;
      garbage_state_ = candidate_.state;
    }
    drop_candidate();
    accept(s);
    return Verdict::kTrusted;
  }
  const bool agrees = candidate_count_ > 0 && candidate_state_change_ && same_state(candidate_.state, s.state) &&
                      near(s.position, candidate_.position, chain());
  if (!agrees && candidate_count_ > 0 && candidate_state_change_) {
    ++counts_.garbage_states;
    garbage_state_ = candidate_.state;
  }
  candidate_count_ = agrees ? candidate_count_ + 1 : 1;
  candidate_state_change_ = true;
  candidate_ = s;
  candidate_age_ = 0;
  const unsigned needed = config_.confirm + (plausible_transition(trusted_.state, s.state) ? 0U : 1U);
  if (candidate_count_ < needed) return Verdict::kPending;
  drop_candidate();
  accept(s);
  return Verdict::kTrusted;
}

}  // namespace joule::drives
