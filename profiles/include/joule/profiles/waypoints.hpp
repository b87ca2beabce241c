// SPDX-License-Identifier: Apache-2.0
#pragma once
// A move through timed waypoints with the least copper: from rest at 0, through each waypoint's
// position at its time with whatever velocity is best, to rest at the last one.
//
// Method (exact). The copper of J·α + b·ω is ∝ ∫(α + kω)² (k = b/J); its Euler–Lagrange equation
// between waypoints is α'' = k²α (k = 0: α linear, the cubic spline), and at a waypoint with a
// free velocity the natural conditions make the velocity and the acceleration continuous (only
// the jerk jumps). With the knot accelerations α_i and velocities v_i as unknowns, each interval
// gives two linear equations (its velocity and position change as an arc from α_i to α_(i+1)),
// so the optimum is one dense solve of 2N unknowns (N intervals, at most kMaxWaypoints). Without
// friction and with one waypoint it is the paper's unlimited optimum (M = 12); with friction,
// optimal's cosh shape.
//
// The velocity is 0 at both ends but the acceleration steps there, as the unlimited optimum's
// does. With a jerk limit the plan is instead the least ∫α² whose acceleration starts and ends at
// 0 and changes at most J per second: the cubic spline with jerk-limited ramps at its ends,
// α = clip(ℓ, −J·min(t, T − t), J·min(t, T − t)) for a piecewise linear multiplier ℓ found by
// Newton's method on the convex dual (exact, see waypoints.cpp). Its shape leaves friction out
// (∫α², the frictionless copper; copper_integral still counts it). Where the jerk would have to
// bind between the ends too (ℓ steeper than J), or no jerk-limited start reaches the first
// waypoint in time, the limit binds and the plan is refused as for the others.

#include <cstddef>
#include <cstdint>
#include <span>

#include "joule/profiles/kind.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::profiles {

inline constexpr std::size_t kMaxWaypoints = 16;

struct Waypoint {
  double at_s = 0.0;          // from the move's start
  double position_rad = 0.0;  // from the move's start position
};

enum class WaypointResult : std::uint8_t {
  kOk,
  kInvalid,     // no waypoints, more than kMaxWaypoints, times not increasing from > 0, not finite
  kInfeasible,  // a limit binds: binding_waypoint, binding_limit, shortest_scale
};

enum class WaypointLimit : std::uint8_t { kNone, kVelocity, kAcceleration, kJerk };

struct WaypointPlan {
  WaypointResult result = WaypointResult::kInvalid;
  Profile profile{};                // kOk: the move; kInfeasible: the plan that broke the limit
  double times_s[kMaxWaypoints]{};  // the waypoints' times the plan uses (chosen, with free times)
  std::size_t count = 0;
  // kInfeasible: the waypoint (0-based) that ends the interval where the limit binds most, the
  // limit, and by how much every time must stretch (all of them, in proportion) for the limits to
  // hold: the shortest feasible timing is times_s × shortest_scale.
  std::size_t binding_waypoint = 0;
  WaypointLimit binding_limit = WaypointLimit::kNone;
  double shortest_scale = 1.0;
  double copper_integral = 0.0;  // ∫(α + kω)² dt (rad²/s³): copper = R J²/kt² times this
};

// Through the waypoints at their times. `friction_rate_per_s` = b/J (0: none). Allocation-free.
WaypointPlan plan_waypoints(std::span<const Waypoint> waypoints, double friction_rate_per_s,
                            const Limits& limits) noexcept;

// The same with free times: only the last waypoint's time (the duration) is kept, the others are
// chosen for the least copper (BFGS over the intervals' log-shares, at most 100 steps) from the
// cheapest of a few first guesses that fits the limits (shares growing with a power of each
// interval's distance, and the given times where they increase within the duration: never more
// copper than those, and never refused where they fit). The limits are then checked as
// plan_waypoints does.
WaypointPlan plan_waypoints_free_times(std::span<const Waypoint> waypoints, double friction_rate_per_s,
                                       const Limits& limits) noexcept;

// Several axes through their waypoints at shared free times, for the least summed copper: each
// axis's copper_integral weighted by its copper_weight (r·(J·gear/K_M)², the joules of one unit
// of it), so that the times favour the axis whose copper costs most. Every axis has the same
// number of waypoints; the first axis's times are the duration (its last) and a first guess.
// out[a] is axis a's plan (kInvalid on bad input, then false). Allocation-free.
inline constexpr std::size_t kMaxWaypointAxes = 16;
struct WaypointAxis {
  std::span<const Waypoint> waypoints;
  double friction_rate_per_s = 0.0;
  Limits limits{};
  double copper_weight = 1.0;
};
bool plan_waypoints_free_times(std::span<const WaypointAxis> axes, std::span<WaypointPlan> out) noexcept;

const char* to_string(WaypointLimit limit) noexcept;

}  // namespace joule::profiles
