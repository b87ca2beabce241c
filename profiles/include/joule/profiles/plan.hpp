// SPDX-License-Identifier: Apache-2.0
#pragma once
// Energy-optimal timing: for a kind, a move (θ, T), the axis limits and optionally the motor,
// the time parameters that minimise the copper energy (the motor's J²∫α² + b²∫ω²; ∫α² alone
// without a motor), over the feasible parameters.
//
// Feasibility is decided by the kind's exact shortest duration (closed form for the optimum, the
// parabola, the trapezoid and the spline; for the S- and AS-curve a bisection of their closed-form
// feasibility): every T at or above it is planned, within every limit to 1e-9 relative, and
// every T below it refused with that duration. Nothing recurses; every loop is bounded.
//
// Choices where the paper is silent:
// - S- and AS-curves have their infimum at the trapezoid as x1 -> 0. Without a jerk limit x1 is
//   held at the paper's floor 0.01 (kJerkTimeFloor) and the plan's note says so; with a jerk limit
//   x1 is the shortest jerk time the limit allows (for the AS-curve the limit applies to both the
//   acceleration and the R2-scaled deceleration jerk).
// - The parabola and the trapezoid step their acceleration: no finite jerk limit can be met.
// - `optimal` with a motor whose viscous friction b > 0 minimises J²∫α² + b²∫ω² (the arcs of
//   optimal.hpp at κ = bT/J); where those arcs cannot meet the jerk limit (just above the
//   shortest duration) it falls back to the frictionless optimum and the note says so.
// - The AS-curve's R2 is searched within [1/64, 64], in the feasible interval around 1: the
//   limits are symmetric, so an AS-curve is feasible only where the S-curve is, and both share
//   one shortest duration.

#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/kind.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::profiles {

inline constexpr double kJerkTimeFloor = 0.01;

enum class TimingMode { kOptimal, kPaper };

// A plan is a fixed-size value: planning allocates nothing unless it fails (the exception's
// message) or a caller asks for the note.
struct Plan {
  enum Note : unsigned {
    kZeroMove = 1u << 0,
    kViscousNotInShape = 1u << 1,
    kPaperTiming = 1u << 2,
    kJerkTimeFromLimit = 1u << 3,
    kJerkTimeAtFloor = 1u << 4,
    kVelocityBinds = 1u << 5,
    kAccelerationBinds = 1u << 6,
    kJerkBinds = 1u << 7,
    kBatteryObjective = 1u << 8,      // the motor's objective is the battery's
    kBatteryShapeInFamily = 1u << 9,  // optimal's shape searched within its friction family
    kBatteryKindShape = 1u << 10,     // ... and a kind's family cost the battery less
    kBatteryRefined = 1u << 11,       // ... then refined to the battery's own (battery_shape.hpp)
  };
  Profile profile;
  unsigned notes = 0;  // Note bits

  // What was chosen and why, for humans; empty when nothing to say.
  std::string note() const;
};

// A move that no parameters of the kind can do under the limits.
class InfeasibleMove : public std::invalid_argument {
 public:
  InfeasibleMove(const std::string& what, std::string binding_limit, double minimum_duration_s);
  // "velocity", "acceleration", "jerk" or several joined by " and ".
  const std::string& binding_limit() const noexcept { return binding_; }
  // The shortest feasible duration for this kind (infinity when no duration helps).
  double minimum_duration_s() const noexcept { return minimum_duration_; }

 private:
  std::string binding_;
  double minimum_duration_;
};

// Throws std::invalid_argument for bad input (θ, T, limits, motor), InfeasibleMove when the
// limits cannot be met.
Plan plan_move(Kind kind, double theta_rad, double duration_s, const Limits& limits = {},
               const std::optional<Motor>& motor = std::nullopt, TimingMode mode = TimingMode::kOptimal);

// Explicit timing, checked against the limits.
Plan plan_move(Kind kind, const Timing& timing, double theta_rad, double duration_s, const Limits& limits = {});

// The shortest duration for which plan_move(kind, ...) succeeds, and the limits binding there.
struct MinimumDuration {
  double duration_s = 0.0;
  std::string binding_limit;
};
MinimumDuration minimum_duration(Kind kind, double theta_rad, const Limits& limits,
                                 TimingMode mode = TimingMode::kOptimal);

// Energy-optimal duration: the T that minimises the energy drawn with regeneration plus standby,
// electrical_j + P0·T (for the battery objective, battery_j + P0·T), no longer than `deadline_s`
// when given. Needs fixed losses (standby power
// or constant torque) or a deadline, else the energy keeps falling as T grows.
struct DurationPlan {
  Plan plan;
  Energy energy;
  bool deadline_bound = false;  // the deadline, not the energy minimum, set T
};
DurationPlan optimize_duration(Kind kind, double theta_rad, const Limits& limits, const Motor& motor,
                               std::optional<double> deadline_s = std::nullopt, TimingMode mode = TimingMode::kOptimal);

// Several axes moving together share one duration; each has its own θ, limits and motor.
struct AxisMove {
  Kind kind = Kind::kOptimal;
  double theta_rad = 0.0;
  Limits limits{};
  Motor motor{};
};
struct MultiAxisPlan {
  double duration_s = 0.0;
  std::vector<Plan> plans;
  std::vector<Energy> energies;
  bool deadline_bound = false;
};
// With `duration_s`, plans every axis for it; the shortest feasible duration is the longest of
// the axes' minimums.
MultiAxisPlan plan_axes(std::span<const AxisMove> axes, double duration_s, TimingMode mode = TimingMode::kOptimal);
// Chooses the shared duration that minimises the axes' summed energy.
MultiAxisPlan optimize_axes_duration(std::span<const AxisMove> axes, std::optional<double> deadline_s = std::nullopt,
                                     TimingMode mode = TimingMode::kOptimal);

}  // namespace joule::profiles
