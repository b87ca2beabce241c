// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/homing.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace joule::vdrive {

namespace {
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr std::uint16_t kTargetReached = 1U << 10;
constexpr std::uint16_t kHomingAttained = 1U << 12;
constexpr std::uint16_t kHomingError = 1U << 13;
}  // namespace

std::uint32_t digital_inputs(const HomingSwitches& s, double p) noexcept {
  std::uint32_t in = 0;
  if (s.negative_limit_rad && p <= *s.negative_limit_rad) in |= digital_input::kNegativeLimitSwitch;
  if (s.positive_limit_rad && p >= *s.positive_limit_rad) in |= digital_input::kPositiveLimitSwitch;
  if (s.home_switch_rad && p >= *s.home_switch_rad) in |= digital_input::kHomeSwitch;
  return in;
}

bool homing_method_supported(int m) noexcept {
  return (m >= 1 && m <= 4) || (m >= 17 && m <= 20) || (m >= 33 && m <= 35) || m == 37;
}

void Homing::add(Seek seek, double direction, bool zero_speed, bool latch) noexcept {
  if (count_ < kMaxStages) stages_[count_++] = {seek, direction, zero_speed, latch};
}

// The stages of each method. The home switch is a positive one (active above its position):
// 3 and 19 find the home on the negative side of its edge (the last approach moving negative),
// 4 and 20 on the positive side (moving positive); 1-4 then take the next index pulse.
void Homing::plan(int method, double p) noexcept {
  const std::uint32_t in = digital_inputs(switches_, p);
  const bool neg = (in & digital_input::kNegativeLimitSwitch) != 0;
  const bool pos = (in & digital_input::kPositiveLimitSwitch) != 0;
  const bool home = (in & digital_input::kHomeSwitch) != 0;
  count_ = stage_ = 0;
  switch (method) {
    case 1:
    case 17:
      if (!neg) add(Seek::kNegativeLimitOn, -1, false, false);
      add(Seek::kNegativeLimitOff, +1, true, method == 17);
      if (method == 1) add(Seek::kIndex, +1, true, true);
      break;
    case 2:
    case 18:
      if (!pos) add(Seek::kPositiveLimitOn, +1, false, false);
      add(Seek::kPositiveLimitOff, -1, true, method == 18);
      if (method == 2) add(Seek::kIndex, -1, true, true);
      break;
    case 3:
    case 19:
      if (!home) add(Seek::kHomeOn, +1, false, false);
      add(Seek::kHomeOff, -1, true, method == 19);
      if (method == 3) add(Seek::kIndex, -1, true, true);
      break;
    case 4:
      if (home) {
        add(Seek::kHomeOff, -1, false, false);
        add(Seek::kHomeOn, +1, true, false);
      } else {
        add(Seek::kHomeOn, +1, false, false);
      }
      add(Seek::kIndex, +1, true, true);
      break;
    case 20:
      if (!home) {
        add(Seek::kHomeOn, +1, false, false);
        add(Seek::kHomeOff, -1, false, false);
      } else {
        add(Seek::kHomeOff, -1, false, false);
      }
      add(Seek::kHomeOn, +1, true, true);
      break;
    case 33: add(Seek::kIndex, -1, true, true); break;
    case 34: add(Seek::kIndex, +1, true, true); break;
    default: break;
  }
}

void Homing::start(const Parameters& p, double position_rad, double velocity_rad_s) noexcept {
  p_ = p;
  last_position_ = position_rad;
  demand_ = velocity_rad_s;
  home_.reset();
  if (!homing_method_supported(p.method) || !(p.speed_search_rad_s > 0.0) || !(p.speed_zero_rad_s > 0.0) ||
      !(p.acceleration_rad_s2 > 0.0)) {
    fail();
    return;
  }
  if (p.method == 35 || p.method == 37) {
    home_ = position_rad;
    ++homes_;
    status_ = Status::kStopping;
    return;
  }
  plan(p.method, position_rad);
  status_ = Status::kRunning;
}

void Homing::interrupt() noexcept {
  if (status_ == Status::kRunning) status_ = Status::kIdle;
}

void Homing::fail() noexcept { status_ = Status::kErrorMoving; }

void Homing::reset() noexcept {
  status_ = Status::kIdle;
  demand_ = 0.0;
  home_.reset();
}

std::optional<double> Homing::found(const Stage& s, double before, double now) const noexcept {
  const double moved = now - before;
  if (moved * s.direction <= 0.0) return std::nullopt;  // the event counts only moving the stage's way
  if (s.seek == Seek::kIndex) {
    const double k_before = std::floor((before - switches_.index_phase_rad) / kTwoPi);
    const double k_now = std::floor((now - switches_.index_phase_rad) / kTwoPi);
    if (k_now > k_before) return switches_.index_phase_rad + (k_before + 1.0) * kTwoPi;
    if (k_now < k_before) return switches_.index_phase_rad + k_before * kTwoPi;
    return std::nullopt;
  }
  // A switch edge: which switch, and whether it is looked for turning on or off.
  const bool negative = s.seek == Seek::kNegativeLimitOn || s.seek == Seek::kNegativeLimitOff;
  const bool positive = s.seek == Seek::kPositiveLimitOn || s.seek == Seek::kPositiveLimitOff;
  const bool on = s.seek == Seek::kNegativeLimitOn || s.seek == Seek::kPositiveLimitOn || s.seek == Seek::kHomeOn;
  const std::uint32_t bit = negative   ? digital_input::kNegativeLimitSwitch
                            : positive ? digital_input::kPositiveLimitSwitch
                                       : digital_input::kHomeSwitch;
  const bool was = (digital_inputs(switches_, before) & bit) != 0;
  const bool is = (digital_inputs(switches_, now) & bit) != 0;
  if (was != is && is == on) {
    return negative   ? switches_.negative_limit_rad
           : positive ? switches_.positive_limit_rad
                      : switches_.home_switch_rad;
  }
  return std::nullopt;
}

double Homing::step(double position_rad, double dt_s) noexcept {
  const double before = last_position_;
  last_position_ = position_rad;
  double target = 0.0;
  if (status_ == Status::kRunning && stage_ < count_) {
    const Stage& s = stages_[stage_];
    const std::uint32_t in = digital_inputs(switches_, position_rad);
    const bool negative_seek = s.seek == Seek::kNegativeLimitOn || s.seek == Seek::kNegativeLimitOff;
    const bool positive_seek = s.seek == Seek::kPositiveLimitOn || s.seek == Seek::kPositiveLimitOff;
    if ((demand_ < 0.0 && (in & digital_input::kNegativeLimitSwitch) != 0 && !negative_seek) ||
        (demand_ > 0.0 && (in & digital_input::kPositiveLimitSwitch) != 0 && !positive_seek)) {
      fail();  // ran into a limit switch the method does not look for
    } else if (const std::optional<double> at = found(s, before, position_rad)) {
      if (s.latch) {
        home_ = at;
        ++homes_;
        status_ = Status::kStopping;
      } else {
        ++stage_;
      }
    }
    if (status_ == Status::kRunning) {
      const Stage& next = stages_[stage_];
      target = next.direction * (next.zero_speed ? p_.speed_zero_rad_s : p_.speed_search_rad_s);
    }
  }
  const double dv = p_.acceleration_rad_s2 * dt_s;
  demand_ += std::clamp(target - demand_, -dv, dv);
  if (demand_ == 0.0) {
    if (status_ == Status::kStopping) status_ = Status::kAttained;
    if (status_ == Status::kErrorMoving) status_ = Status::kError;
  }
  return demand_;
}

std::uint16_t Homing::statusword_bits(bool at_rest) const noexcept {
  const std::uint16_t reached = at_rest ? kTargetReached : 0;
  switch (status_) {
    case Status::kIdle: return active() ? 0 : reached;
    case Status::kRunning: return 0;
    case Status::kStopping: return kHomingAttained;
    case Status::kAttained: return kHomingAttained | reached;
    case Status::kErrorMoving: return kHomingError;
    case Status::kError: return kHomingError | reached;
  }
  return 0;
}

}  // namespace joule::vdrive
