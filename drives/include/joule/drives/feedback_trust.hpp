// SPDX-License-Identifier: Apache-2.0
#pragma once
// Which of a drive's samples (TPDO 1: statusword and position) the master may believe. A sample
// is trusted only when it agrees with the last trusted one: the same state, and a position the
// axis can reach in the time elapsed, in a window that never grows past a few periods however
// many samples were missed. What does not agree is never used:
// - another state is a candidate until the next sample shows it too (two in a row; three for a
//   change CiA 402 does not have), so no single frame can change what the master does, and a
//   state that came from one frame and is contradicted is reported as garbage;
// - a position outside the window is a jump: never the position. While the drive applies torque
//   it is a fault; during a homing agreeing jumps are the drive's new origin;
// - after a reset (a boot-up, a feedback loss) samples confirm each other, one period apart,
//   before they count; after a loss only where the drive can have got to since its last sample.
// Pure and allocation-free: CyclicDrive feeds it on the real-time path; tested on its own.

#include <algorithm>
#include <cstdint>

#include "joule/drives/cia402.hpp"

namespace joule::drives {

// Whether CiA 402's state machine can go from `from` to `to` between two samples: along the
// enabling chain (a drive may take several steps in one period), back towards Switch On
// Disabled, into quick stop from Operation Enabled, and from anywhere into fault handling. A
// change it lacks needs one more confirming sample.
bool plausible_transition(State from, State to) noexcept;

struct Sample {
  State state = State::kNotReadyToSwitchOn;
  std::uint16_t statusword = 0;
  std::int32_t position = 0;  // increments
};

struct TrustConfig {
  double max_step = 0.0;        // increments a real sample can move per SYNC period (0: not checked)
  unsigned window_periods = 4;  // the window's cap: it never grows past this many periods
  unsigned confirm = 2;         // consecutive samples that make a new state (one more when CiA 402 lacks the change)
  unsigned establish = 3;       // consecutive agreeing samples that make untrusted feedback trusted
};

enum class Verdict : std::uint8_t {
  kTrusted,   // the sample is the drive's feedback now
  kPending,   // not yet: it waits for the next samples to confirm it
  kRejected,  // a position jump of a drive that applies torque
};

class FeedbackTrust {
 public:
  explicit FeedbackTrust(const TrustConfig& config = {}) noexcept : config_(config) {}
  void set_max_step(double increments_per_period) noexcept { config_.max_step = increments_per_period; }

  // Forget what was trusted: samples must confirm each other again. `origin_open`: after a
  // boot-up the drive counts from a new origin; after a feedback loss the old one still holds
  // (a re-established position far from it is reported as a jump).
  void reset(bool origin_open) noexcept;
  // A homing sets the drive's new origin: agreeing jumps are taken as it.
  void set_homing(bool homing) noexcept { homing_ = homing; }
  // One SYNC period passed: the window for the next sample and the feedback's age.
  void period() noexcept {
    if (age_ < 0xFFFFFFFFU) ++age_;
    if (sample_age_ < 0xFFFFFFFFU) ++sample_age_;
    if (candidate_age_ < 0xFFFFFFFFU) ++candidate_age_;
  }
  Verdict take(const Sample& sample) noexcept;

  bool established() const noexcept { return established_; }
  const Sample& trusted() const noexcept { return trusted_; }
  unsigned age_periods() const noexcept { return age_; }  // since the last trusted sample
  // The last two samples within the window (trusted, or a state not yet confirmed) were one
  // period apart: their position difference, for a velocity the master can believe.
  bool has_step() const noexcept { return has_step_; }
  std::int32_t last_step() const noexcept { return last_step_; }
  std::int32_t previous_step() const noexcept { return previous_step_; }
  bool has_previous_step() const noexcept { return has_previous_step_; }

  // What was seen, counted; the caller reports what grew.
  struct Counts {
    std::uint64_t garbage_states = 0;  // a state from one frame that the next samples contradicted
    std::uint64_t enabled_jumps = 0;   // position jumps of a drive that applies torque (a fault)
    std::uint64_t new_origins = 0;     // agreeing jumps in a homing: its new origin
    std::uint64_t far_chains = 0;      // after a loss, samples agreeing on a place the drive cannot have reached
    std::uint64_t alternations = 0;    // jumps that go back and forth between two positions: two sources
  };
  const Counts& counts() const noexcept { return counts_; }
  State garbage_state() const noexcept { return garbage_state_; }  // the last one reported
  std::int32_t jump_from() const noexcept { return jump_from_; }   // the last jump: trusted position
  std::int32_t jump_to() const noexcept { return jump_to_; }       // and where the sample said

 private:
  // A drive applies torque in these: a jump there is a fault, never a new origin.
  static bool powered(State s) noexcept { return s == State::kOperationEnabled || s == State::kQuickStopActive; }
  // Fault reaction active and fault are one state here: a drive passes the first in a sample.
  static bool same_state(State a, State b) noexcept;
  double window() const noexcept;
  bool near(std::int32_t a, std::int32_t b, double limit) const noexcept;
  void accept(const Sample& s) noexcept;
  Verdict take_untrusted(const Sample& s) noexcept;
  Verdict take_jump(const Sample& s) noexcept;
  Verdict take_state(const Sample& s) noexcept;
  // How far apart two candidates may be and still agree.
  double chain() const noexcept { return config_.max_step * std::max(config_.window_periods, 1U); }
  void step_from(const Sample& s) noexcept;
  void drop_candidate() noexcept;

  TrustConfig config_;
  bool established_ = false;
  bool origin_open_ = true;
  bool homing_ = false;
  bool had_trusted_ = false;  // trusted_ is from before a reset (for the jump report)
  Sample trusted_{};
  unsigned age_ = 0;
  // Samples waiting for confirmation: a new state, a chain that establishes trust, or a jump
  // that may be a new origin.
  Sample candidate_{};
  unsigned candidate_count_ = 0;
  unsigned candidate_age_ = 0;           // periods since the last candidate
  bool candidate_state_change_ = false;  // the candidate differs from the trusted state
  // The last jump rejected: a trusted sample between it and the next that agrees with it is a
  // second source.
  bool have_jump_ = false;
  bool trusted_since_jump_ = false;
  std::int32_t last_jump_ = 0;
  unsigned sample_age_ = 0;       // periods since the last sample within the window
  std::int32_t last_sample_ = 0;  // its position
  bool has_step_ = false, has_previous_step_ = false;
  std::int32_t last_step_ = 0, previous_step_ = 0;
  Counts counts_{};
  State garbage_state_ = State::kNotReadyToSwitchOn;
  std::int32_t jump_from_ = 0, jump_to_ = 0;
};

}  // namespace joule::drives
