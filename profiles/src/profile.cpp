// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/profile.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include "arc.hpp"

namespace joule::profiles {
namespace {

// ∫(a0 + jτ)² dτ over [0, d].
double acc_sq(double a0, double j, double d) noexcept { return a0 * a0 * d + a0 * j * d * d + j * j * d * d * d / 3.0; }

// ∫(v0 + a0τ + jτ²/2)² dτ over [0, d].
double vel_sq(double v0, double a0, double j, double d) noexcept {
  const double d2 = d * d, d3 = d2 * d, d4 = d3 * d, d5 = d4 * d;
  return v0 * v0 * d + v0 * a0 * d2 + (a0 * a0 + v0 * j) * d3 / 3.0 + a0 * j * d4 / 4.0 + j * j * d5 / 20.0;
}

detail::Arc arc_of(const Segment& s) noexcept {
  return {s.rate, s.duration_s, s.velocity, s.acceleration, s.end_acceleration};
}

State eval(const Segment& s, double tau) noexcept {
  if (s.rate > 0.0) {
    const detail::ArcState a = arc_of(s).at(tau);
    return {s.position + a.position, a.velocity, a.acceleration, a.jerk};
  }
  return {s.position + tau * (s.velocity + tau * (s.acceleration / 2.0 + tau * s.jerk / 6.0)),
          s.velocity + tau * (s.acceleration + tau * s.jerk / 2.0), s.acceleration + tau * s.jerk, s.jerk};
}

// Where the acceleration of an arc crosses zero inside it (a velocity extremum), by bisection;
// negative when it does not.
double arc_zero(const Segment& s) noexcept {
  if (!(s.acceleration * s.end_acceleration < 0.0)) return -1.0;
  const detail::Arc arc = arc_of(s);
  double lo = 0.0, hi = s.duration_s;
  for (int i = 0; i < 60; ++i) {
    const double mid = (lo + hi) / 2.0;
    ((arc.at(mid).acceleration > 0.0) == (s.acceleration > 0.0) ? lo : hi) = mid;
  }
  return (lo + hi) / 2.0;
}

}  // namespace

State segment_state(const Segment& s, double tau_s) noexcept { return eval(s, tau_s); }

Profile Profile::from_shape(Kind kind, const Timing& timing, std::span<const Piece> shape, double theta_rad,
                            double duration_s) noexcept {
  Profile p;
  p.kind_ = kind;
  p.timing_ = timing;
  p.theta_ = theta_rad;
  p.duration_ = duration_s;
  const double T = duration_s;
  const double a_scale = theta_rad / (T * T);
  const double j_scale = a_scale / T;

  double t = 0.0, pos = 0.0, vel = 0.0, m = 0.0;
  double prev_acc_end = 0.0;
  bool steps = false;
  // A step is a jump the size of the shape's accelerations, not the rounding of a jerk segment
  // that ends at zero (short jerk times make the normalised accelerations large).
  double scale = 1.0;
  for (const Piece& piece : shape) {
    scale = std::max({scale, std::abs(piece.acceleration), std::abs(piece.end_acceleration_of())});
  }
  double peak_j = 0.0;
  for (const Piece& piece : shape) {
    if (piece.duration <= 0.0 || p.count_ == kMaxSegments) continue;
    Segment s{t * T, piece.duration * T, pos, vel, piece.acceleration * a_scale, piece.jerk * j_scale};
    const double tol = 1e-9 * scale;
    if (std::abs(piece.acceleration - prev_acc_end) > tol) steps = true;
    if (piece.rate > 0.0) {
      // ∫α² of an arc does not depend on its starting velocity.
      m += detail::Arc(piece.rate, piece.duration, 0.0, piece.acceleration, piece.end_acceleration)
               .acceleration_squared();
      s.rate = piece.rate / T;
      s.end_acceleration = piece.end_acceleration * a_scale;
      const detail::Arc arc = arc_of(s);
      s.jerk = arc.at(0.0).jerk;
      peak_j = std::max({peak_j, std::abs(s.jerk), std::abs(arc.at(s.duration_s).jerk)});
    } else {
      m += acc_sq(piece.acceleration, piece.jerk, piece.duration);
      peak_j = std::max(peak_j, std::abs(s.jerk));
    }
    p.take_segment(s);
    const State end = eval(s, s.duration_s);
    p.segments_[p.count_++] = s;
    t += piece.duration;
    pos = end.position;
    vel = end.velocity;
    prev_acc_end = piece.end_acceleration_of();
  }
  if (std::abs(prev_acc_end) > 1e-9 * scale) steps = true;
  p.m_ = m;
  p.peak_jerk_ = (steps && theta_rad != 0.0) ? std::numeric_limits<double>::infinity() : peak_j;
  return p;
}

void Profile::take_segment(const Segment& s) noexcept {
  if (s.rate > 0.0) {
    const detail::Arc arc = arc_of(s);
    int_acc_sq_ += arc.acceleration_squared();
    int_vel_sq_ += arc.velocity_squared();
  } else {
    int_acc_sq_ += acc_sq(s.acceleration, s.jerk, s.duration_s);
    int_vel_sq_ += vel_sq(s.velocity, s.acceleration, s.jerk, s.duration_s);
  }
  const State end = eval(s, s.duration_s);
  peak_acceleration_ = std::max({peak_acceleration_, std::abs(s.acceleration), std::abs(end.acceleration)});
  peak_velocity_ = std::max({peak_velocity_, std::abs(s.velocity), std::abs(end.velocity)});
  const double tau = s.rate > 0.0 ? arc_zero(s) : s.jerk != 0.0 ? -s.acceleration / s.jerk : -1.0;
  if (tau > 0.0 && tau < s.duration_s) peak_velocity_ = std::max(peak_velocity_, std::abs(eval(s, tau).velocity));
}

State Profile::at(double t_s) const noexcept {
  if (count_ == 0) return {};
  if (!(t_s >= 0.0)) return {0.0, start_velocity_, start_acceleration_, 0.0};
  if (t_s >= duration_) return {theta_ + end_velocity_ * (t_s - duration_), end_velocity_, 0.0, 0.0};
  std::size_t i = 0;
  while (i + 1 < count_ && t_s >= segments_[i + 1].start_s) ++i;
  return eval(segments_[i], t_s - segments_[i].start_s);
}

Profile Profile::from_segments(Kind kind, std::span<const Segment> segments) noexcept {
  Profile p;
  p.kind_ = kind;
  double peak_j = 0.0, t = 0.0;
  double prev_acc = segments.empty() ? 0.0 : segments[0].acceleration;
  bool steps = false;
  for (const Segment& in : segments) {
    if (!(in.duration_s > 0.0) || p.count_ == kMaxSegments) continue;
    Segment s = in;
    s.start_s = t;
    if (!(s.rate > 0.0)) s.rate = 0.0;
    const double scale = std::max({1.0, std::abs(prev_acc), std::abs(s.acceleration)});
    if (std::abs(s.acceleration - prev_acc) > 1e-9 * scale) steps = true;
    if (s.rate > 0.0) {  // an arc: its jerk at the start is its own, the largest at an end
      const detail::Arc arc = arc_of(s);
      s.jerk = arc.at(0.0).jerk;
      peak_j = std::max({peak_j, std::abs(s.jerk), std::abs(arc.at(s.duration_s).jerk)});
    }
    peak_j = std::max(peak_j, std::abs(s.jerk));
    p.take_segment(s);
    const State end = eval(s, s.duration_s);
    if (p.count_ == 0) {
      p.start_velocity_ = s.velocity;
      p.start_acceleration_ = s.acceleration;
    }
    p.segments_[p.count_++] = s;
    t += s.duration_s;
    prev_acc = end.acceleration;
    p.theta_ = end.position;
    p.end_velocity_ = end.velocity;
  }
  if (std::abs(prev_acc) > 1e-9 * std::max(1.0, p.peak_acceleration_)) steps = true;
  p.duration_ = t;
  p.peak_jerk_ = steps ? std::numeric_limits<double>::infinity() : peak_j;
  p.m_ = p.theta_ != 0.0 ? t * t * t / (p.theta_ * p.theta_) * p.int_acc_sq_ : 0.0;
  return p;
}

Profile Profile::within(double delay_s, double total_s) const noexcept {
  const double after_s = total_s - delay_s - duration_;
  const double still = 1e-9 * (1.0 + peak_velocity_);  // at rest, to rounding
  if (count_ == 0 || !(delay_s >= 0.0) || after_s < -1e-12 * total_s || std::abs(start_velocity_) > still ||
      std::abs(end_velocity_) > still || count_ + 2 > kMaxSegments)
    return {};
  std::array<Segment, kMaxSegments> segs{};
  std::size_t n = 0;
  if (delay_s > 0.0) segs[n++] = Segment{0.0, delay_s};
  for (std::size_t i = 0; i < count_; ++i) segs[n++] = segments_[i];
  if (after_s > 0.0) {
    Segment rest{};
    rest.duration_s = after_s;
    rest.position = theta_;
    segs[n++] = rest;
  }
  Profile p = from_segments(kind_, {segs.data(), n});
  p.timing_ = timing_;
  return p;
}

std::size_t paper_shape(Kind kind, const Timing& timing, std::array<Piece, kMaxSegments>& out) noexcept {
  const double x1 = timing.x1, x2 = timing.x2, r2 = timing.r2;
  switch (kind) {
    case Kind::kParabolic: out[0] = {1.0, 6.0, -12.0}; return 1;
    case Kind::kTrapezoid: {
      const double a = 1.0 / (x1 * (1.0 - x1));
      out[0] = {x1, a, 0.0};
      out[1] = {1.0 - 2.0 * x1, 0.0, 0.0};
      out[2] = {x1, -a, 0.0};
      return 3;
    }
    case Kind::kQuadraticSpline:
    case Kind::kSCurve:
    case Kind::kAsCurve: {
      const double y2 = kind == Kind::kQuadraticSpline ? x1 : x2;
      const double r = kind == Kind::kAsCurve ? r2 : 1.0;
      const double v = 2.0 / (2.0 - (x1 + y2) * (1.0 + r));
      const double a = v / y2;
      const double j = a / x1;
      out[0] = {x1, 0.0, j};
      out[1] = {y2 - x1, a, 0.0};
      out[2] = {x1, a, -j};
      out[3] = {1.0 - (x1 + y2) * (1.0 + r), 0.0, 0.0};
      out[4] = {r * x1, 0.0, -j / (r * r)};
      out[5] = {r * (y2 - x1), -a / r, 0.0};
      out[6] = {r * x1, -a / r, j / (r * r)};
      return 7;
    }
    case Kind::kOptimal: return 0;
  }
  return 0;
}

std::string validate_move(double theta_rad, double duration_s) {
  if (!std::isfinite(theta_rad)) return "theta must be a finite number of radians";
  if (!std::isfinite(duration_s) || !(duration_s > 0.0)) {
    char buffer[96];
    std::snprintf(buffer, sizeof buffer, "duration = %g s is outside 0 < duration < infinity", duration_s);
    return buffer;
  }
  return {};
}

Profile make_profile(Kind kind, const Timing& timing, double theta_rad, double duration_s) {
  if (kind == Kind::kOptimal) {
    throw std::invalid_argument("optimal: its shape follows from the limits; use plan_move()");
  }
  if (std::string e = validate_move(theta_rad, duration_s); !e.empty()) throw std::invalid_argument(e);
  if (std::string e = validate(kind, timing); !e.empty()) throw std::invalid_argument(e);
  std::array<Piece, kMaxSegments> shape{};
  const std::size_t n = paper_shape(kind, timing, shape);
  return Profile::from_shape(kind, timing, std::span(shape.data(), n), theta_rad, duration_s);
}

double closed_form_m(Kind kind, const Timing& t) noexcept {
  const double x1 = t.x1, x2 = t.x2, r2 = t.r2;
  switch (kind) {
    case Kind::kParabolic: return 12.0;
    case Kind::kTrapezoid: return 2.0 / (x1 * (1.0 - x1) * (1.0 - x1));
    case Kind::kQuadraticSpline: return 4.0 / (3.0 * x1 * (1.0 - 2.0 * x1) * (1.0 - 2.0 * x1));
    case Kind::kSCurve: return 2.0 * (3.0 * x2 - x1) / (3.0 * x2 * x2 * (1.0 - x1 - x2) * (1.0 - x1 - x2));
    case Kind::kAsCurve: {
      const double d = 2.0 - (x1 + x2) * (r2 + 1.0);
      return 4.0 / (d * d) * (3.0 * x2 - x1) / (3.0 * x2 * x2) * (1.0 + 1.0 / r2);
    }
    case Kind::kOptimal: break;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

}  // namespace joule::profiles
