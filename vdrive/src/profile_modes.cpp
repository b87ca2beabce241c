// SPDX-License-Identifier: Apache-2.0
#include "joule/vdrive/profile_modes.hpp"

#include <algorithm>
#include <cmath>

#include "joule/drives/cia402.hpp"

namespace joule::vdrive {

void ProfilePosition::follow(double motor_position_rad) noexcept {
  position_ = motor_position_rad;
  target_ = position_;
  velocity_ = acceleration_ = 0.0;
  piece_count_ = 0;
  buffered_ = halted_ = false;
  t_ = 0.0;
}

void ProfilePosition::add(State& s, double duration_s, double acceleration, double jerk) noexcept {
  if (!(duration_s > 0.0) || piece_count_ >= pieces_.size()) return;
  pieces_[piece_count_++] = {duration_s, acceleration, jerk};
  const double h = duration_s;
  s.x += s.v * h + acceleration * h * h / 2.0 + jerk * h * h * h / 6.0;
  s.v += acceleration * h + jerk * h * h / 2.0;
  s.a = acceleration + jerk * h;
}

void ProfilePosition::plan(const Parameters& p, bool halt) noexcept {
  last_ = p;
  p0_ = position_;
  v0_ = velocity_;
  t_ = 0.0;
  piece_count_ = 0;
  if (p.jerk_rad_s3 > 0.0)
    plan_jerk_limited(p, halt);
  else
    plan_linear(p, halt);
}

// The trapezoid from the generator's state to the target (or, halted, to rest).
void ProfilePosition::plan_linear(const Parameters& p, bool halt) noexcept {
  const double A = std::max(p.acceleration_rad_s2, 1e-12);
  const double D = p.deceleration_rad_s2 > 0.0 ? p.deceleration_rad_s2 : A;
  const double V = std::max(p.velocity_rad_s, 1e-12);
  State end{p0_, v0_, 0.0};
  auto add = [this, &end](double duration, double acceleration) { this->add(end, duration, acceleration, 0.0); };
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

// The jerk-limited ramps: from a moving state to rest first, then the S-curve from rest.
void ProfilePosition::plan_jerk_limited(const Parameters& p, bool halt) noexcept {
  const double J = p.jerk_rad_s3;
  const double A = std::max(p.acceleration_rad_s2, 1e-12);
  const double D = p.deceleration_rad_s2 > 0.0 ? p.deceleration_rad_s2 : A;
  const double V = std::max(p.velocity_rad_s, 1e-12);
  State end{p0_, v0_, acceleration_};
  // To rest at D: the acceleration to −D (or as far as stopping needs) at J, a hold, back to 0.
  // A deceleration that stops it before it is off turns it round first (twice at most).
  for (int turn = 0; turn < 3 && (end.v != 0.0 || end.a != 0.0); ++turn) {
    const double s = end.v > 0.0 || (end.v == 0.0 && end.a > 0.0) ? 1.0 : -1.0;
    const double u = s * end.v, b = s * end.a;  // mirrored: u ≥ 0
    if (b < 0.0 && b * b / (2.0 * J) >= u) {    // taking the deceleration off alone passes rest
      add(end, -b / J, s * b, s * J);
      continue;
    }
    const double d = std::sqrt(u * J + b * b / 2.0);  // the deceleration that just stops it
    if (d <= D) {
      add(end, (b + d) / J, s * b, -s * J);
      add(end, d / J, -s * d, s * J);
    } else {
      add(end, std::abs(b + D) / J, s * b, b > -D ? -s * J : s * J);
      const double u1 = s * end.v;
      add(end, std::max(0.0, (u1 - D * D / (2.0 * J)) / D), -s * D, 0.0);
      add(end, D / J, -s * D, s * J);
    }
    if (std::abs(end.v) < 1e-12 * V) end.v = 0.0;
    if (std::abs(end.a) < 1e-12 * A) end.a = 0.0;
  }
  if (halt) return;
  const double left = target_ - end.x;
  if (left == 0.0) return;
  const double dir = left > 0.0 ? 1.0 : -1.0, dist = std::abs(left);
  // A ramp from rest to vp (or back) at the limit a: how long it takes.
  auto ramp_s = [J](double vp, double a) { return vp >= a * a / J ? vp / a + a / J : 2.0 * std::sqrt(vp / J); };
  auto covers = [&](double vp) { return vp * (ramp_s(vp, A) + ramp_s(vp, D)) / 2.0; };
  double peak = V;
  if (covers(V) > dist) {  // no cruise at V: the peak that covers the distance, by bisection
    double lo = 0.0, hi = V;
    for (int i = 0; i < 100; ++i) {
      const double mid = (lo + hi) / 2.0;
      (covers(mid) > dist ? hi : lo) = mid;
    }
    peak = lo;
  }
  if (!(peak > 0.0)) return;
  auto ramp = [&](double a, double sign) {
    if (peak >= a * a / J) {
      add(end, a / J, 0.0, sign * J);
      add(end, peak / a - a / J, sign * a, 0.0);
      add(end, a / J, sign * a, -sign * J);
    } else {
      const double top = std::sqrt(peak * J);
      add(end, top / J, 0.0, sign * J);
      add(end, top / J, sign * top, -sign * J);
    }
  };
  ramp(A, dir);
  add(end, (dist - covers(peak)) / peak, 0.0, 0.0);
  ramp(D, -dir);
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
  double x = p0_, v = v0_, a = 0.0, t = t_;
  bool done = true;
  for (std::size_t i = 0; i < piece_count_; ++i) {
    const Piece& q = pieces_[i];
    const double h = std::min(t, q.duration_s);
    x += v * h + q.acceleration * h * h / 2.0 + q.jerk * h * h * h / 6.0;
    v += q.acceleration * h + q.jerk * h * h / 2.0;
    a = q.acceleration + q.jerk * h;
    t -= h;
    if (t <= 0.0 && h < q.duration_s) {
      done = false;
      break;
    }
  }
  if (done) {
    piece_count_ = 0;
    velocity_ = acceleration_ = 0.0;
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
    acceleration_ = a;
  }
  return position_;
}

double ProfileVelocity::step(double target_rad_s, double acceleration_rad_s2, double period_s) noexcept {
  const double a = acceleration_rad_s2 * period_s;
  velocity_ += std::clamp(target_rad_s - velocity_, -a, a);
  return velocity_;
}

}  // namespace joule::vdrive
