// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/profile_modes.hpp"

#include <algorithm>
#include <cmath>

#include "joule/drives/cia402.hpp"

namespace joule::vdrive {

void ProfilePosition::follow(double motor_position_rad) noexcept {
  position_ = motor_position_rad;
  target_ = position_;
  velocity_ = 0.0;
  piece_count_ = 0;
  buffered_ = halted_ = false;
  t_ = 0.0;
}

// The trapezoid from the generator's state to the target (or, halted, to rest).
void ProfilePosition::plan(const Parameters& p, bool halt) noexcept {
  last_ = p;
  p0_ = position_;
  v0_ = velocity_;
  t_ = 0.0;
  piece_count_ = 0;
  const double A = std::max(p.acceleration_rad_s2, 1e-12);
  const double D = p.deceleration_rad_s2 > 0.0 ? p.deceleration_rad_s2 : A;
  const double V = std::max(p.velocity_rad_s, 1e-12);
  auto add = [this](double duration, double acceleration) {
    if (duration > 0.0 && piece_count_ < pieces_.size()) pieces_[piece_count_++] = {duration, acceleration};
  };
  double v = v0_, left = target_ - p0_;
  const double stop = v * std::abs(v) / (2.0 * D);  // signed distance a stop at D takes
  if (halt || v * left < 0.0 || std::abs(stop) > std::abs(left)) {
    add(std::abs(v) / D, v > 0.0 ? -D : D);  // to rest first (past the target, or away from it)
    if (halt) return;
    left -= stop;
    v = 0.0;
  }
  if (left == 0.0) return;
  const double dir = left > 0.0 ? 1.0 : -1.0, s = std::abs(left), u = std::abs(v);
  if (u > V) {  // faster than the profile velocity: down to it, cruise, down to rest
    add((u - V) / D, -dir * D);
    const double cruise = (s - (u * u - V * V) / (2.0 * D) - V * V / (2.0 * D)) / V;
    add(std::max(cruise, 0.0), 0.0);
    add(V / D, -dir * D);
    return;
  }
  // The peak that covers s rising at A from u and falling at D to rest, capped at V.
  const double peak = std::min(V, std::sqrt((s + u * u / (2.0 * A)) / (1.0 / (2.0 * A) + 1.0 / (2.0 * D))));
  const double rise = (peak * peak - u * u) / (2.0 * A), fall = peak * peak / (2.0 * D);
  add((peak - u) / A, dir * A);
  add(std::max(s - rise - fall, 0.0) / peak, 0.0);
  add(peak / D, -dir * D);
}

double ProfilePosition::step(std::uint16_t controlword, double target_rad, double origin_rad, const Parameters& p,
                             double period_s) noexcept {
  const bool bit4 = (controlword & drives::controlword::kNewSetpoint) != 0;
  const bool halt = (controlword & drives::controlword::kHalt) != 0;
  if (bit4 && !prev_bit4_) {
    const double target = target_rad + ((controlword & drives::controlword::kRelative) != 0 ? position_ : origin_rad);
    const bool running = !at_target();
    if (running && (controlword & drives::controlword::kChangeSetImmediately) == 0) {
      buffered_ = true;
      buffered_target_ = target;
    } else {
      target_ = target;
      buffered_ = false;
      plan(p, halt);
    }
    acknowledged_ = true;
  }
  if (!bit4) acknowledged_ = false;
  prev_bit4_ = bit4;
  if (halt != halted_) {  // braking to rest, or on to the target from where it rests
    halted_ = halt;
    plan(p, halt);
  }
  if (piece_count_ == 0 && !halt && position_ != target_) plan(p, false);  // a target without a plan
  t_ += period_s;
  // The plan's state at t_: the pieces in turn, exactly.
  double x = p0_, v = v0_, t = t_;
  bool done = true;
  for (std::size_t i = 0; i < piece_count_; ++i) {
    const double h = std::min(t, pieces_[i].duration_s);
    x += v * h + 0.5 * pieces_[i].acceleration * h * h;
    v += pieces_[i].acceleration * h;
    t -= h;
    if (t <= 0.0 && h < pieces_[i].duration_s) {
      done = false;
      break;
    }
  }
  if (done) {
    piece_count_ = 0;
    velocity_ = 0.0;
    position_ = halt ? x : target_;
    p0_ = position_;  // at rest from here
    v0_ = 0.0;
    if (!halt && buffered_) {  // the next set-point, from rest at this one
      buffered_ = false;
      target_ = buffered_target_;
      plan(p, false);
    }
  } else {
    position_ = x;
    velocity_ = v;
  }
  return position_;
}

double ProfileVelocity::step(double target_rad_s, double acceleration_rad_s2, double period_s) noexcept {
  const double a = acceleration_rad_s2 * period_s;
  velocity_ += std::clamp(target_rad_s - velocity_, -a, a);
  return velocity_;
}

}  // namespace joule::vdrive
