// SPDX-License-Identifier: Apache-2.0
#pragma once
// A rest-to-rest move as a sequence of constant-jerk segments (and, for the energy optimum with
// viscous friction, arcs α'' = k²α). Acceleration may step between
// segments (parabola, trapezoid, unlimited-jerk optimum); such steps make the peak jerk infinite.
// Evaluation is exact and allocates nothing.

#include <array>
#include <cstddef>
#include <span>
#include <string>

#include "joule/profiles/kind.hpp"

namespace joule::profiles {

struct State {
  double position = 0.0;      // rad from the start of the move
  double velocity = 0.0;      // rad/s
  double acceleration = 0.0;  // rad/s²
  double jerk = 0.0;          // rad/s³
};

struct Segment {
  double start_s = 0.0;
  double duration_s = 0.0;
  double position = 0.0;  // state at the start of the segment
  double velocity = 0.0;
  double acceleration = 0.0;
  double jerk = 0.0;  // constant over the segment, or at its start on an arc
  // An arc of the energy optimum with viscous friction (rate k = b/J > 0, 1/s): α'' = k²α from
  // `acceleration` to `end_acceleration`. 0: constant jerk.
  double rate = 0.0;
  double end_acceleration = 0.0;
};

// One piece of a shape in normalised units (θ = T = 1): duration, starting acceleration, jerk;
// or, with a rate κ = kT > 0, an arc α'' = κ²α from `acceleration` to `end_acceleration` (the
// jerk is then ignored).
struct Piece {
  double duration = 0.0;
  double acceleration = 0.0;
  double jerk = 0.0;
  double rate = 0.0;
  double end_acceleration = 0.0;
  double end_acceleration_of() const noexcept { return rate > 0.0 ? end_acceleration : acceleration + jerk * duration; }
};

// The friction optimum: 4 + cruise + 4; a plan from any state: a brake phase, then the envelope's
// and the multiplier's pieces (from_state.hpp); waypoints: one per interval and, with a jerk
// limit, the ramps at the ends (waypoints.hpp); a battery's own shape: 20 (battery_shape.hpp),
// and room for a rest before and after it (a start staggered on a shared DC bus, within()).
inline constexpr std::size_t kMaxSegments = 22;

// A segment's state `tau_s` into it (position from the move's start).
State segment_state(const Segment& s, double tau_s) noexcept;

class Profile {
 public:
  Profile() = default;

  // Builds the move from a normalised shape (θ = T = 1) scaled to `theta_rad` (any sign, or zero)
  // and `duration_s` > 0. The shape's pieces must end at rest at position 1.
  static Profile from_shape(Kind kind, const Timing& timing, std::span<const Piece> shape, double theta_rad,
                            double duration_s) noexcept;

  // A move given as its segments in SI units, each with its start state, positions from the move's
  // start, one after another from t = 0 (plans from any state, from_state.hpp; waypoints,
  // waypoints.hpp). A segment with a rate is an arc to its end_acceleration (its jerk is then
  // computed). Before 0 it is in its start state; after T it goes on at its end velocity. At most
  // kMaxSegments are kept.
  static Profile from_segments(Kind kind, std::span<const Segment> segments) noexcept;

  // This rest-to-rest move started `delay_s` into a move of `total_s`: at rest before, at rest at
  // its end after (the same kind, integrals and peaks; M is the longer move's). Empty (duration
  // 0) when it does not fit in total_s or two more segments do not fit in kMaxSegments.
  Profile within(double delay_s, double total_s) const noexcept;

  Kind kind() const noexcept { return kind_; }
  const Timing& timing() const noexcept { return timing_; }
  double theta() const noexcept { return theta_; }
  double duration() const noexcept { return duration_; }
  std::span<const Segment> segments() const noexcept { return {segments_.data(), count_}; }

  // Position, velocity, acceleration and jerk at `t_s`; before 0 the start state (at rest for a
  // rest-to-rest move), after T the end position moving on at the end velocity (at rest).
  // At a segment boundary the later segment's values are returned.
  State at(double t_s) const noexcept;

  double start_velocity() const noexcept { return start_velocity_; }
  double start_acceleration() const noexcept { return start_acceleration_; }
  double end_velocity() const noexcept { return end_velocity_; }

  double peak_velocity() const noexcept { return peak_velocity_; }
  double peak_acceleration() const noexcept { return peak_acceleration_; }
  // Infinity when the acceleration steps anywhere (parabola, trapezoid).
  double peak_jerk() const noexcept { return peak_jerk_; }

  // Exact integrals over the move: ∫α² dt (rad²/s³) and ∫ω² dt (rad²/s).
  double integral_acceleration_squared() const noexcept { return int_acc_sq_; }
  double integral_velocity_squared() const noexcept { return int_vel_sq_; }

  // The paper's normalised energy coefficient M = (T³/θ²)∫α² dt: a property of the shape only,
  // defined for θ = 0 too.
  double m() const noexcept { return m_; }

 private:
  // A segment's part of the integrals and the peaks.
  void take_segment(const Segment& s) noexcept;

  Kind kind_ = Kind::kParabolic;
  Timing timing_{};
  double theta_ = 0.0;
  double duration_ = 0.0;
  std::array<Segment, kMaxSegments> segments_{};
  std::size_t count_ = 0;
  double peak_velocity_ = 0.0;
  double peak_acceleration_ = 0.0;
  double peak_jerk_ = 0.0;
  double int_acc_sq_ = 0.0;
  double int_vel_sq_ = 0.0;
  double m_ = 0.0;
  double start_velocity_ = 0.0, start_acceleration_ = 0.0, end_velocity_ = 0.0;
};

// The normalised shape of a paper kind (not `optimal`, whose shape depends on the limits).
// Returns the number of pieces written to `out`, 0 if the timing is invalid for the kind.
std::size_t paper_shape(Kind kind, const Timing& timing, std::array<Piece, kMaxSegments>& out) noexcept;

// A paper kind at explicit timing. Throws std::invalid_argument naming the bad parameter and its
// valid range (timing, θ not finite, T <= 0 or not finite).
Profile make_profile(Kind kind, const Timing& timing, double theta_rad, double duration_s);

// The paper's closed form of M for each kind (notes table); the parabola is 12.
double closed_form_m(Kind kind, const Timing& timing) noexcept;

// Checks θ and T; empty when valid.
std::string validate_move(double theta_rad, double duration_s);

}  // namespace joule::profiles
