// SPDX-License-Identifier: Apache-2.0
#pragma once
// Energy-optimal moves from any state: from velocity v0 and acceleration a0 (position 0) to the
// position θ with velocity v1 and acceleration 0 at the duration T, with the least ∫α² under the
// velocity, acceleration and jerk limits (the copper loss of a frictionless motor, J²R/K²·∫α²).
// Retargets, velocity commands and waypoints plan with it.
//
// Method. The problem is convex. Its Lagrangian makes α the pointwise projection of a multiplier
// function ℓ(t) onto the envelope the limits and the boundary accelerations leave,
//     L(t) = max(a0 − J·t, −J·(T − t), −A) <= α(t) <= U(t) = min(a0 + J·t, J·(T − t), A),
// which is jerk-limited whenever ℓ is (|ℓ'| <= J). ℓ is affine, c0 + c1·t, while the velocity limit
// does not bind; where it binds, ℓ = s·(min(t − ta, 0) + max(t − tb, 0)): zero over a cruise at ±V
// from ta to tb (the rest-to-rest optimum of optimal.hpp is the special case v0 = a0 = v1 = 0).
// c0 and c1 come from a safeguarded Newton iteration on the two moments ∫α and ∫(T − t)α (the
// velocity and position to make up), with nested bracketed searches as its fallback; the cruise's
// s, ta, tb from Newton's method on its three moments (from triangular ramps, or else from the
// affine plan as a cruise of no length), with nested bracketed searches as the last resort. Where
// the unclipped line already peaks beyond 1.1 V the cruise is tried first. The envelope is split
// once per plan into pieces with one bounding line each side, so each evaluation of α is a walk
// over them. Every loop is bounded; nothing allocates or throws.
//
// A state outside the limits (|v0| > V, |a0| > A, or an overshoot of V that the jerk limit cannot
// avoid, v0 + a0·|a0|/2J > V) is first brought inside them as fast as the limits allow (as
// Ruckig's brake phase does): the acceleration back to A, then a time-optimal change to ±V at rest
// acceleration. The plan starts from where that ends.

#include <cstdint>

#include "joule/profiles/kind.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::profiles {

struct MotionState {
  double velocity = 0.0;      // rad/s
  double acceleration = 0.0;  // rad/s²
};

struct Target {
  double position = 0.0;  // rad from the start
  double velocity = 0.0;  // rad/s; the acceleration at the end is 0
};

enum class FromStateResult : std::uint8_t {
  kOk,
  kBadInput,       // a value not finite, T <= 0, a limit <= 0, |v1| above the velocity limit
  kInfeasible,     // no move within the limits reaches the target in T
  kNoConvergence,  // the searches did not settle (a bug if it ever shows: the tests count them)
};

struct FromStatePlan {
  FromStateResult result = FromStateResult::kBadInput;
  Profile profile;              // kind kOptimal; position from the start, any start and end velocity
  double brake_s = 0.0;         // the part spent bringing the state inside the limits first
  bool velocity_binds = false;  // the plan cruises at ±V
};

// The least-∫α² move from `start` to `target` in `duration_s`.
FromStatePlan plan_from_state(const MotionState& start, const Target& target, double duration_s,
                              const Limits& limits) noexcept;

// The shortest duration at or above `from_s` at which plan_from_state() finds a move, to 1e-9
// relative; infinity when none up to `horizon_s`, NaN for bad input. From a moving state the
// feasible durations can have a gap (a state that is too fast to stop short of the target in a
// middle duration, but can in a shorter one by passing it at speed, or a longer one by coming
// back): a refusal inside it names both ends, shortest_from_state(from 0) and from the duration.
double shortest_from_state(const MotionState& start, const Target& target, const Limits& limits, double from_s = 0.0,
                           double horizon_s = 3600.0) noexcept;

// A velocity command's change: from `start` to the velocity v1 at acceleration 0 in
// `duration_s`, the position free, with the least ∫α² under the limits. With one moment to make
// up (∫α = v1 − v0) the multiplier is a constant, so α is that constant clipped to the envelope
// (a trapezoid of acceleration with jerk-limited ramps): found by Brent's method, bounded, allocation
// free. A state outside the limits is brought inside them first, as plan_from_state() does.
FromStatePlan plan_velocity_change(const MotionState& start, double v1, double duration_s,
                                   const Limits& limits) noexcept;
// How long a velocity command's change takes: |Δv| at `acceleration` (at most the limit) with the
// jerk limit's ramps, and never less than the shortest the limits allow (found to 1e-9).
double velocity_change_duration(const MotionState& start, double v1, double acceleration,
                                const Limits& limits) noexcept;

// The s-curve from any state, in `duration_s`: the classic double S of the time-optimal
// jerk-limited generators (Ruckig's family for a duration longer than its shortest): the velocity
// changed at the jerk limit to a cruise v_c (the acceleration held at the limit where it reaches
// it), a cruise, and changed the same way to v1 at acceleration 0; v_c is the one (of all that end
// at the target, found by bracketing and bisection) with the least ∫α². Needs all three limits and
// a state within them (else kBadInput); kInfeasible where no cruise velocity within ±V ends at the
// target in the duration (the family's own shortest duration is above the optimum's). What a plan
// from state costs less than; not a kind jouled runs.
FromStatePlan plan_scurve_from_state(const MotionState& start, const Target& target, double duration_s,
                                     const Limits& limits) noexcept;

// The shortest duration at or above `from_s` at which plan_scurve_from_state() finds a move, to
// 1e-9 relative (at or above shortest_from_state(): no profile is faster than the optimum's
// family allows); infinity when none up to `horizon_s`.
double shortest_scurve_from_state(const MotionState& start, const Target& target, const Limits& limits,
                                  double from_s = 0.0, double horizon_s = 3600.0) noexcept;

// By kind: kOptimal plans with plan_from_state(), kSCurve with plan_scurve_from_state(); any other
// kind cannot start from a moving state (kBadInput).
FromStatePlan plan_from_state_as(Kind kind, const MotionState& start, const Target& target, double duration_s,
                                 const Limits& limits) noexcept;
double shortest_from_state_as(Kind kind, const MotionState& start, const Target& target, const Limits& limits,
                              double from_s = 0.0, double horizon_s = 3600.0) noexcept;

const char* to_string(FromStateResult r) noexcept;

}  // namespace joule::profiles
