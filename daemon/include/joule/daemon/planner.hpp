// SPDX-License-Identifier: Apache-2.0
#pragma once
// Move planning on the worker thread: a request (axes and targets in SI units, absolute or
// relative, a duration or `auto` within a deadline, a profile kind and timing) checked against
// the axes' limits and their state, and turned into the cycle's move command. Nothing is sent
// for a move that cannot be done: it is refused with the reason and, where a longer duration
// would do, the shortest feasible one. A move to an axis that is moving is refused, not queued:
// the caller decides what comes next, and a queued move could start from a position nobody
// expected.

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "joule/config/config.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {

struct MoveTarget {
  std::string axis;
  double value_rad = 0.0;  // the target, or the distance when the move is relative
};

struct MoveRequest {
  std::vector<MoveTarget> targets;
  bool relative = false;
  std::optional<double> duration_s;                 // nothing: the energy-optimal duration (`auto`)
  std::optional<double> deadline_s;                 // for `auto`
  std::optional<profiles::Kind> kind;               // default: each axis's configured profile
  std::optional<profiles::TimingMode> timing_mode;  // default: each axis's configured timing
  std::optional<profiles::Timing> timing;           // explicit x1/x2/r2 (needs a duration and a paper kind)
  profiles::Limits limits{};                        // tightens the axes' limits for this move, never widens them
  // A retarget: axes that move are taken over where they are, each planned `optimal` from its
  // reference state (position, velocity, acceleration) to the target at rest; those at rest start
  // as in any move. The cycle replans from the state of the cycle it takes effect in.
  bool replace = false;
  // Axes on a dc bus with stagger: false keeps them starting together for this move (a path that
  // must stay coordinated); nothing: the dc bus's setting.
  std::optional<bool> stagger;
  // Through timed waypoints (profiles/waypoints.hpp): each with its targets for every axis of the
  // move, the last one the end (`targets` are then its); no time on any of them: times chosen for
  // the least copper within `duration_s` (one axis).
  struct Waypoint {
    std::optional<double> at_s;
    std::vector<MoveTarget> targets;
  };
  std::vector<Waypoint> waypoints;
};

struct PlannedAxis {
  std::size_t index = 0;
  std::string name;
  canopen::NodeId node = 0;
  profiles::Plan plan;
  profiles::Energy predicted{};
  // What the plan minimised, and the efficiencies its battery energy (predicted and measured) counts.
  profiles::Objective objective = profiles::Objective::kCopper;
  double regen_efficiency = 1.0, motoring_efficiency = 1.0;
  double peak_current_a = 0.0;  // predicted by the motor model
  double start_rad = 0.0;
  double target_rad = 0.0;
  std::string timing;  // "optimal", "paper", "explicit", "from-state" (a retarget) or "waypoints"
  // A retarget: the reference state it was planned from (the cycle's own is a few cycles on).
  double start_velocity_rad_s = 0.0, start_acceleration_rad_s2 = 0.0;
  profiles::Limits limits{};  // what it was planned under (the cycle replans under the same)
  // The request's limits that were looser than the axis's (which then apply), each named.
  std::vector<std::string> looser_limits;
  // mode pp: the profile handed to the drive's own generator by SDO before the move starts:
  // 0x6081 in increments/s, 0x6083 = 0x6084 in increments/s² at the motor and, for an S-curve
  // (0x6086 = 3, the jerk-limited ramp), the profile jerk 0x60A4 in increments/s³ (0: a trapezoid,
  // 0x6086 = 0), rounded so that it still covers the distance in the planned duration; the
  // duration it then takes.
  struct DriveProfile {
    std::uint32_t velocity = 0, acceleration = 0, deceleration = 0, jerk = 0;
    double duration_s = 0.0;
    // 0x607A in increments, for a drive whose PDOs cannot carry it: written by SDO too.
    std::optional<std::int32_t> target;
  };
  std::optional<DriveProfile> drive_profile;
  // On a dc bus that staggers: the axis starts this long into the move and rests before its end
  // (its profile then has the rests in it).
  double start_offset_s = 0.0;
};

// A dc bus the move's axes share (config dc_buses): the supply's predicted energy for them
// (their summed power over the move), and, where the planner staggered their starts, what the
// same axes cost starting together.
struct PlannedSupply {
  std::size_t dc_bus = 0;         // index into Config::dc_buses
  std::vector<std::size_t> axes;  // indices into PlannedMove::axes
  profiles::SupplyEnergy predicted{};
  bool staggered = false;
  double together_battery_j = 0.0;  // every axis over the whole duration, starting together
};

struct PlannedMove {
  double duration_s = 0.0;
  bool deadline_bound = false;
  bool replace = false;
  std::vector<PlannedAxis> axes;
  std::vector<PlannedSupply> supplies;
};

class MoveRefused : public std::runtime_error {
 public:
  explicit MoveRefused(const std::string& what, std::optional<double> minimum_duration_s = std::nullopt,
                       std::string binding_limit = {})
      : std::runtime_error(what), minimum_duration_s_(minimum_duration_s), binding_limit_(std::move(binding_limit)) {}
  std::optional<double> minimum_duration_s() const noexcept { return minimum_duration_s_; }
  const std::string& binding_limit() const noexcept { return binding_limit_; }

 private:
  std::optional<double> minimum_duration_s_;
  std::string binding_limit_;
};

// The motor of an axis as the energy model sees it (gear included).
profiles::Motor axis_motor(const config::AxisConfig& axis);
// The axis limits for planning: the configured v/a/j, tightened by the request, and an
// acceleration limit implied by the current limit (K·I − τ0 − b·ω_max at the motor over J·gear).
profiles::Limits planning_limits(const config::AxisConfig& axis, const profiles::Limits& tighten);
// Those of `requested` that are looser than the axis's own limits, as "jerk 5000 rad/s³ is looser
// than the axis's 400 rad/s³" (the axis's apply: a request only tightens).
std::vector<std::string> looser_limits(const config::AxisConfig& axis, const profiles::Limits& requested);
// The largest motor current the model predicts for a profile.
double predicted_peak_current_a(const profiles::Profile& profile, const profiles::Motor& motor);

// A velocity command for axis `index`: its bus up, the axis ready (at rest, moving or jogging),
// the velocity within its limit. Throws MoveRefused.
void check_velocity(const config::Config& config, const Status& status, std::size_t index, double velocity_rad_s);

// The trapezoid a PP drive's generator runs for `plan` (a trapezoid of `theta_rad`): its
// velocity rounded to the drive's integer, the acceleration then chosen (and rounded) for the
// duration. Throws MoveRefused for a move below one increment per second or beyond 32 bits.
PlannedAxis::DriveProfile drive_profile(const config::AxisConfig& axis, const profiles::Profile& plan);

// Throws MoveRefused. A move to a jogging axis replaces the jog (as "replace" does).
PlannedMove plan_move(const config::Config& config, const Status& status, const MoveRequest& request);
Command move_command(const PlannedMove& move, std::uint32_t move_id);

}  // namespace joule::daemon
