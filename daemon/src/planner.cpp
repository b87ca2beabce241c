// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/planner.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/profiles/from_state.hpp"
#include "joule/profiles/waypoints.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <set>
#include <utility>

namespace joule::daemon {
namespace {

std::string fmt(double v) { return profiles::format_number(v); }

std::size_t find_axis(const config::Config& c, const std::string& name) {
  for (std::size_t i = 0; i < c.axes.size(); ++i) {
    if (c.axes[i].name == name) return i;
  }
  std::string names;
  for (const auto& a : c.axes) names += (names.empty() ? "" : ", ") + a.name;
  throw MoveRefused("unknown axis '" + name + "' (axes: " + names + ")");
}

void check_ready(const config::AxisConfig& a, const AxisStatus& s, bool replace) {
  if (s.lost) throw MoveRefused("axis '" + a.name + "' is lost: no heartbeat from node " + std::to_string(a.node));
  if (s.needs_setup) throw MoveRefused("axis '" + a.name + "' rebooted and is being configured again");
  if (!s.homed) {
    throw MoveRefused("axis '" + a.name + "' is not homed: its incremental encoder has no reference since " +
                      (s.phase == Phase::kHoming ? "the homing now running" : "it powered up") + " (joulectl home " +
                      a.name + "); its position limits are not trusted until then");
  }
  if (s.position_unverified) {
    throw MoveRefused("axis '" + a.name + "' rebooted and its incremental encoder counts from a new origin (now " +
                      fmt(s.position_rad) +
                      " rad): check where it is, then confirm-position (or set encoder_type: absolute)");
  }
  if (s.phase == Phase::kStopping && s.move_id == 0)
    throw MoveRefused("axis '" + a.name +
                      "' is being brought to rest: it turned when it was enabled; moves are refused, not queued");
  const bool replaceable = replace && (s.phase == Phase::kMoving || s.phase == Phase::kSettling);
  if (s.phase != Phase::kHolding && !replaceable)
    throw MoveRefused("axis '" + a.name + "' is " + std::string(to_string(s.phase)) + " (move " +
                      std::to_string(s.move_id) + "); moves are refused, not queued" +
                      (s.phase == Phase::kMoving || s.phase == Phase::kSettling ? " (\"replace\": true takes it over)"
                       : replace ? " (a retarget takes over a move, not a " + std::string(to_string(s.phase)) + ")"
                                 : ""));
  if (s.state == drives::State::kFault || s.state == drives::State::kFaultReactionActive) {
    throw MoveRefused("axis '" + a.name + "' is in Fault (error code " + canopen::hex16(s.last_error_code) +
                      "): fault-reset first");
  }
  if (s.state != drives::State::kOperationEnabled || s.enable != drives::EnableStatus::kEnabled) {
    throw MoveRefused("axis '" + a.name + "' is not enabled (state " + std::string(drives::to_string(s.state)) +
                      "): enable it first");
  }
}

}  // namespace

profiles::Motor axis_motor(const config::AxisConfig& a) {
  profiles::Motor m = a.motor.model;
  m.gear_ratio = a.gear_ratio;
  return m;
}

profiles::Limits planning_limits(const config::AxisConfig& a, const profiles::Limits& t) {
  profiles::Limits l = a.limits.motion;
  l.velocity = std::min(l.velocity, t.velocity);
  l.acceleration = std::min(l.acceleration, t.acceleration);
  l.jerk = std::min(l.jerk, t.jerk);
  const profiles::Motor m = axis_motor(a);
  if (std::isfinite(a.limits.current_a) && m.inertia_kg_m2 > 0) {
    const double omega_m = l.has_velocity() ? l.velocity * m.gear_ratio : 0.0;
    const double torque =
        m.torque_constant_nm_a * a.limits.current_a - m.constant_torque_nm - m.viscous_nm_s_rad * omega_m;
    const double accel = torque / (m.inertia_kg_m2 * m.gear_ratio);
    if (accel > 0) l.acceleration = std::min(l.acceleration, accel);
  }
  return l;
}

namespace {
// After the plans: the shared supplies' predictions, and staggered starts (defined below).
void plan_supplies(const config::Config& c, const std::vector<profiles::AxisMove>& moves, profiles::TimingMode mode,
                   std::optional<bool> may_stagger, PlannedMove& out);
}  // namespace

double predicted_peak_current_a(const profiles::Profile& p, const profiles::Motor& m) {
  if (p.duration() <= 0 || m.torque_constant_nm_a <= 0) return 0.0;
  double peak = 0.0;
  const double sign = p.theta() >= 0 ? 1.0 : -1.0;
  auto at = [&](double t) {
    const profiles::State s = p.at(t);
    const double torque = m.inertia_kg_m2 * s.acceleration * m.gear_ratio +
                          m.viscous_nm_s_rad * s.velocity * m.gear_ratio +
                          (p.theta() != 0 ? sign * m.constant_torque_nm : 0.0);
    peak = std::max(peak, std::abs(torque / m.torque_constant_nm_a));
  };
  constexpr int kSamples = 400;
  for (int k = 0; k <= kSamples; ++k) at(p.duration() * k / kSamples);
  for (const auto& seg : p.segments()) {
    at(seg.start_s);
    at(std::max(0.0, seg.start_s + seg.duration_s - 1e-12));
  }
  return peak;
}

namespace {

// The request's own numbers, bounded; returns the longest duration its axes allow (every number a
// client sends is bounded: the duration and the deadline by the shortest max_duration_s of the
// axes named, the target by the drive's 32-bit position).
double check_request(const config::Config& c, const MoveRequest& r) {
  if (r.targets.empty()) throw MoveRefused("a move needs at least one axis and target");
  if (r.duration_s && !(std::isfinite(*r.duration_s) && *r.duration_s > 0)) {
    throw MoveRefused("duration = " + fmt(*r.duration_s) + " s is outside 0 < duration < infinity");
  }
  if (r.timing && !r.duration_s) throw MoveRefused("explicit timing (x1/x2/r2) needs a duration, not auto");
  if (r.duration_s && r.deadline_s) throw MoveRefused("a deadline goes with an auto duration only");
  for (double l : {r.limits.velocity, r.limits.acceleration, r.limits.jerk}) {
    if (!(l > 0)) throw MoveRefused("a move's limits must be > 0, got " + fmt(l));
  }
  double max_duration_s = std::numeric_limits<double>::infinity();
  for (const MoveTarget& t : r.targets)
    max_duration_s = std::min(max_duration_s, c.axes[find_axis(c, t.axis)].limits.max_duration_s);
  for (const auto& [what, v] : {std::pair{"duration", r.duration_s}, std::pair{"deadline", r.deadline_s}}) {
    if (v && !(*v <= max_duration_s)) {
      throw MoveRefused(std::string(what) + " = " + fmt(*v) +
                        " s is above limits.max_duration_s = " + fmt(max_duration_s) + " s");
    }
  }
  return max_duration_s;
}

// A position the axis is sent to (`what`: "target", "waypoint 2 at"): it fits the drive's 32-bit
// position and lies within the position limits.
void check_position(const config::AxisConfig& a, const std::string& what, double rad) {
  const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
  if (!(std::abs(rad * inc_per_rad) < 2147483647.0)) {
    throw MoveRefused("axis '" + a.name + "': " + what + " " + fmt(rad) +
                      " rad does not fit the drive's 32-bit position (" + fmt(2147483647.0 / inc_per_rad) +
                      " rad at most)");
  }
  if (rad < a.limits.position_min_rad || rad > a.limits.position_max_rad) {
    throw MoveRefused("axis '" + a.name + "': " + what + " " + fmt(rad) + " rad is outside its position limits " +
                      fmt(a.limits.position_min_rad) + " .. " + fmt(a.limits.position_max_rad) + " rad");
  }
}

// One axis of the move: ready, its target within what the drive and the limits allow.
PlannedAxis plan_axis(const config::Config& c, const Status& status, const MoveRequest& r, const MoveTarget& t,
                      std::size_t i) {
  const config::AxisConfig& a = c.axes[i];
  if (status.axes[i].bus != BusState::kUp) {
    throw MoveRefused(c.bus_of(a).interface + " is " + std::string(to_string(status.axes[i].bus)) +
                      ": no move until it returns (axis '" + a.name + "')");
  }
  check_ready(a, status.axes[i], r.replace);
  if (!std::isfinite(t.value_rad)) throw MoveRefused("axis '" + a.name + "': the target is not a number");
  PlannedAxis p;
  p.index = i;
  p.name = a.name;
  p.node = static_cast<canopen::NodeId>(a.node);
  p.start_rad = status.axes[i].reference_rad;
  p.target_rad = r.relative ? p.start_rad + t.value_rad : t.value_rad;
  check_position(a, "target", p.target_rad);
  const profiles::TimingMode mode = r.timing_mode.value_or(a.timing);
  p.timing = r.timing ? "explicit" : mode == profiles::TimingMode::kPaper ? "paper" : "optimal";
  return p;
}

// The plans of every axis, at the request's timing, duration or (auto) the energy-optimal one.
void plan_profiles(const MoveRequest& r, const std::vector<profiles::AxisMove>& moves, profiles::TimingMode mode,
                   PlannedMove& out) {
  try {
    if (r.timing) {
      for (std::size_t k = 0; k < moves.size(); ++k) {
        out.axes[k].plan =
            profiles::plan_move(moves[k].kind, *r.timing, moves[k].theta_rad, *r.duration_s, moves[k].limits);
      }
      out.duration_s = *r.duration_s;
    } else if (r.duration_s) {
      profiles::MultiAxisPlan m = profiles::plan_axes(moves, *r.duration_s, mode);
      for (std::size_t k = 0; k < moves.size(); ++k) out.axes[k].plan = std::move(m.plans[k]);
      out.duration_s = m.duration_s;
    } else {
      profiles::MultiAxisPlan m = profiles::optimize_axes_duration(moves, r.deadline_s, mode);
      for (std::size_t k = 0; k < moves.size(); ++k) out.axes[k].plan = std::move(m.plans[k]);
      out.duration_s = m.duration_s;
      out.deadline_bound = m.deadline_bound;
    }
  } catch (const profiles::InfeasibleMove& e) {
    std::optional<double> shortest;
    if (std::isfinite(e.minimum_duration_s())) shortest = e.minimum_duration_s();
    throw MoveRefused(e.what(), shortest, e.binding_limit());
  } catch (const std::invalid_argument& e) {
    throw MoveRefused(e.what());
  }
}

// What each axis's plan costs, and the current it needs within its limit.
void predict(const config::Config& c, const std::vector<profiles::AxisMove>& moves, PlannedMove& out) {
  for (std::size_t k = 0; k < moves.size(); ++k) {
    PlannedAxis& p = out.axes[k];
    const config::AxisConfig& a = c.axes[p.index];
    p.predicted = profiles::energy(p.plan.profile, moves[k].motor);
    p.objective = moves[k].motor.objective;
    p.regen_efficiency = moves[k].motor.regen_efficiency;
    p.motoring_efficiency = moves[k].motor.motoring_efficiency;
    for (double v : {p.predicted.copper_j, p.predicted.electrical_j, p.predicted.total_j(), p.predicted.battery_j}) {
      if (!std::isfinite(v))
        throw MoveRefused("axis '" + a.name + "': the predicted energy is not finite; the move is refused");
    }
    p.peak_current_a = predicted_peak_current_a(p.plan.profile, moves[k].motor);
    if (p.peak_current_a > a.limits.current_a * (1 + 1e-9)) {
      throw MoveRefused("axis '" + a.name + "': the move needs " + fmt(p.peak_current_a) +
                            " A, above its current limit " + fmt(a.limits.current_a) +
                            " A; take longer or choose another profile",
                        std::nullopt, "current");
    }
  }
}

// The request's axes, each named once, ready and its target checked.
std::vector<PlannedAxis> named_axes(const config::Config& c, const Status& status, const MoveRequest& r) {
  std::set<std::size_t> seen;
  std::vector<PlannedAxis> out;
  for (const MoveTarget& t : r.targets) {
    const std::size_t i = find_axis(c, t.axis);
    if (!seen.insert(i).second) throw MoveRefused("axis '" + t.axis + "' is named twice");
    out.push_back(plan_axis(c, status, r, t, i));
    out.back().looser_limits = looser_limits(c.axes[i], r.limits);
  }
  return out;
}

// Without fixed losses (standby power, constant torque) the energy keeps falling as a move
// lengthens: an auto duration is then the deadline, or refused.
double lossless_auto_duration(const MoveRequest& r, bool& deadline_bound) {
  if (!r.deadline_s) {
    throw MoveRefused(
        "no fixed losses (standby_power and constant_torque are 0): the energy keeps falling as the move "
        "lengthens, so there is no optimal duration; give a duration or a deadline");
  }
  deadline_bound = true;
  return *r.deadline_s;
}

// Golden section on `energy_j(duration)` between the shortest duration and `top` (the deadline or
// max_duration_s; at most ten times the shortest, or 1 s more), to `tolerance` of the duration; an
// infinite energy (a duration that does not fit) is never chosen. Bounded.
template <typename Energy>
double least_energy_duration(double shortest, double top, double tolerance, const MoveRequest& r, bool& deadline_bound,
                             Energy&& energy_j) {
  double lo = shortest * (1.0 + 1e-9), hi = std::min(top, std::max(10.0 * lo, lo + 1.0));
  const double g = (std::sqrt(5.0) - 1.0) / 2.0;
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double f1 = energy_j(x1), f2 = energy_j(x2);
  for (int k = 0; k < 60 && hi - lo > tolerance * hi; ++k) {
    if (f1 <= f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = energy_j(x1);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = energy_j(x2);
    }
  }
  const double best = f1 <= f2 ? x1 : x2, best_j = f1 <= f2 ? f1 : f2;
  deadline_bound = r.deadline_s && best >= *r.deadline_s * (1.0 - tolerance);
  return std::isfinite(best_j) ? best : shortest;
}

// A retarget's axes, each from its reference state.
struct FromStateAxis {
  profiles::MotionState state;
  profiles::Target target;
  profiles::Limits limits;
  profiles::Motor motor;
  profiles::Kind kind = profiles::Kind::kOptimal;  // optimal or s-curve
};

// The shortest duration at or above `from_s` that every axis can do (their feasible durations can
// have gaps, so each axis's next feasible one is taken until they agree; bounded).
double shortest_for_all(const std::vector<FromStateAxis>& axes, double from_s) {
  double t = from_s;
  for (int round = 0; round < 16; ++round) {
    double next = t;
    for (const FromStateAxis& a : axes)
      next = std::max(next, profiles::shortest_from_state_as(a.kind, a.state, a.target, a.limits, t));
    if (!std::isfinite(next) || next == t) return next;
    t = next;
  }
  return t;
}

double summed_energy_j(const std::vector<FromStateAxis>& axes, double duration_s) {
  double sum = 0.0;
  for (const FromStateAxis& a : axes) {
    const profiles::FromStatePlan p = profiles::plan_from_state_as(a.kind, a.state, a.target, duration_s, a.limits);
    if (p.result != profiles::FromStateResult::kOk) return std::numeric_limits<double>::infinity();
    sum += profiles::energy(p.profile, a.motor).total_j();
  }
  return sum;
}

// The retarget's duration: the request's, or (auto) the one of least summed energy (electrical
// plus standby) at or above the shortest, within the deadline.
double replace_duration(const MoveRequest& r, const std::vector<FromStateAxis>& axes, double max_duration_s,
                        bool& deadline_bound) {
  const double shortest = shortest_for_all(axes, 0.0);
  auto refuse_below = [&](double t, const std::string& what) {
    const double next = shortest_for_all(axes, t);
    throw MoveRefused(what + " " + fmt(t) + " s is too short to reach the target from the axes' state within their " +
                          "limits; the shortest that does is " + fmt(std::isfinite(next) ? next : shortest) + " s",
                      std::isfinite(next) ? next : shortest, "velocity, acceleration or jerk");
  };
  if (!std::isfinite(shortest))
    throw MoveRefused("no duration reaches the target from the axes' state within their limits");
  if (r.duration_s) {
    if (summed_energy_j(axes, *r.duration_s) == std::numeric_limits<double>::infinity())
      refuse_below(*r.duration_s, "duration");
    return *r.duration_s;
  }
  double fixed_w = 0.0;
  for (const FromStateAxis& a : axes) fixed_w += a.motor.standby_power_w + a.motor.constant_torque_nm;
  const double hi_limit = r.deadline_s.value_or(max_duration_s);
  if (r.deadline_s && *r.deadline_s < shortest) refuse_below(*r.deadline_s, "the deadline");
  if (!(fixed_w > 0.0)) return lossless_auto_duration(r, deadline_bound);
  // The energy of a duration in a gap of the feasible ones is infinite and is never chosen.
  return least_energy_duration(shortest, hi_limit, 1e-6, r, deadline_bound,
                               [&](double t) { return summed_energy_j(axes, t); });
}

PlannedMove plan_replace(const config::Config& c, const Status& status, const MoveRequest& r, double max_duration_s) {
  if (r.timing) throw MoveRefused("explicit timing (x1/x2/r2) is for a paper kind from rest; a retarget plans optimal");
  // A retarget plans optimal (the least copper from any state) unless asked for an s-curve (the
  // double S at the limits); the other kinds' shapes start at rest.
  const profiles::Kind kind =
      r.kind && *r.kind == profiles::Kind::kSCurve ? profiles::Kind::kSCurve : profiles::Kind::kOptimal;
  if (r.kind && *r.kind != profiles::Kind::kOptimal && *r.kind != profiles::Kind::kSCurve) {
    throw MoveRefused("a " + std::string(profiles::to_string(*r.kind)) +
                      " cannot start from a moving state (its shape starts at rest, its acceleration steps or it "
                      "has no jerk phase to take a moving acceleration over); a retarget plans optimal (the least "
                      "copper from any state) or s-curve");
  }
  PlannedMove out;
  out.replace = true;
  std::vector<FromStateAxis> axes;
  for (PlannedAxis& p : named_axes(c, status, r)) {
    const std::size_t i = p.index;
    const config::AxisConfig& a = c.axes[i];
    p.timing = "from-state";
    const AxisStatus& s = status.axes[i];
    const bool moving = s.phase == Phase::kMoving;
    p.start_velocity_rad_s = moving ? s.reference_velocity_rad_s : 0.0;
    p.start_acceleration_rad_s2 = moving ? s.reference_acceleration_rad_s2 : 0.0;
    p.limits = planning_limits(a, r.limits);
    if (kind == profiles::Kind::kSCurve &&
        !(p.limits.has_velocity() && p.limits.has_acceleration() && p.limits.has_jerk())) {
      throw MoveRefused("axis '" + p.name +
                        "': an s-curve from a moving state runs at the jerk and acceleration limits up to a "
                        "cruise below the velocity limit; give the axis all three");
    }
    axes.push_back({{p.start_velocity_rad_s, p.start_acceleration_rad_s2},
                    {p.target_rad - p.start_rad, 0.0},
                    p.limits,
                    axis_motor(a),
                    kind});
    out.axes.push_back(std::move(p));
  }
  out.duration_s = replace_duration(r, axes, max_duration_s, out.deadline_bound);
  if (!(out.duration_s <= max_duration_s)) {
    throw MoveRefused("the energy-optimal duration " + fmt(out.duration_s) + " s is above limits.max_duration_s = " +
                      fmt(max_duration_s) + " s; give a duration or a deadline");
  }
  for (std::size_t k = 0; k < axes.size(); ++k) {
    PlannedAxis& p = out.axes[k];
    const profiles::FromStatePlan f =
        profiles::plan_from_state_as(axes[k].kind, axes[k].state, axes[k].target, out.duration_s, p.limits);
    if (f.result != profiles::FromStateResult::kOk) {
      throw MoveRefused("axis '" + p.name + "': " + profiles::to_string(f.result) + " from its state in " +
                        fmt(out.duration_s) + " s");
    }
    p.plan.profile = f.profile;
    if (f.velocity_binds) p.plan.notes |= profiles::Plan::kVelocityBinds;
  }
  return out;
}

// The lowest and highest position of a plan (from its start), each segment sampled 256 times.
std::pair<double, double> position_span(const profiles::Profile& plan) {
  double lo = 0.0, hi = 0.0;
  for (const profiles::Segment& seg : plan.segments()) {
    constexpr int kSamples = 256;
    for (int i = 0; i <= kSamples; ++i) {
      const double x = profiles::segment_state(seg, seg.duration_s * i / kSamples).position;
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
  }
  return {lo, hi};
}

static_assert(profiles::kMaxWaypointAxes >= config::kMaxAxes, "every axis of a move can take free waypoint times");

// One axis of a move through waypoints, as planned.
struct WaypointAxisInput {
  PlannedAxis planned;
  std::vector<profiles::Waypoint> waypoints;  // from the axis's start
  double friction_rate_per_s = 0.0;
  profiles::Motor motor{};
};

// Every axis's plan with the last waypoint at `end_s`: at the waypoints' own times, or (free
// times) at the shared times of least summed copper (each axis's weighted by its motor's r·(J/K)²).
std::vector<profiles::WaypointPlan> waypoint_plans(std::vector<WaypointAxisInput>& in, bool free_times, double end_s) {
  std::vector<profiles::WaypointPlan> plans(in.size());
  if (!free_times) {
    for (std::size_t i = 0; i < in.size(); ++i)
      plans[i] = profiles::plan_waypoints(in[i].waypoints, in[i].friction_rate_per_s, in[i].planned.limits);
    return plans;
  }
  std::vector<profiles::WaypointAxis> axes;
  for (WaypointAxisInput& a : in) {
    a.waypoints.back().at_s = end_s;
    const profiles::Motor& m = a.motor;
    const double torque_per_rad_s2 = m.inertia_kg_m2 * m.gear_ratio / m.torque_constant_nm_a;
    const double weight = m.resistance_ohm * torque_per_rad_s2 * torque_per_rad_s2;
    axes.push_back({a.waypoints, a.friction_rate_per_s, a.planned.limits, weight > 0.0 ? weight : 1.0});
  }
  if (!profiles::plan_waypoints_free_times(axes, plans))
    throw MoveRefused("the waypoints' times must increase from above 0 s, each a number");
  return plans;
}

// The energy (electrical plus standby) of every axis's plan, infinite when any is refused.
double waypoint_energy_j(const std::vector<WaypointAxisInput>& in, const std::vector<profiles::WaypointPlan>& plans) {
  double sum = 0.0;
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (plans[i].result != profiles::WaypointResult::kOk) return std::numeric_limits<double>::infinity();
    sum += profiles::energy(plans[i].profile, in[i].motor).total_j();
  }
  return sum;
}

// Free times and `auto`: the last waypoint's time of least summed energy, at or above the shortest
// that fits every axis's limits, within the deadline (or limits.max_duration_s).
double auto_waypoint_end(std::vector<WaypointAxisInput>& in, const MoveRequest& r, double max_duration_s,
                         bool& deadline_bound) {
  const double top = r.deadline_s.value_or(max_duration_s);
  auto energy_at = [&](double t) { return waypoint_energy_j(in, waypoint_plans(in, true, t)); };
  auto fits = [&](double t) { return std::isfinite(energy_at(t)); };
  // The shortest that fits: bracketed by halving or doubling from 1 s, then bisected to 1e-6.
  double lo = 0.0, hi = std::min(1.0, top);
  if (fits(hi)) {
    for (int i = 0; i < 40 && hi > 1e-3 && fits(hi / 2.0); ++i) hi /= 2.0;
    lo = hi / 2.0;
  } else {
    for (int i = 0; i < 40 && hi < top && !fits(hi); ++i) hi = std::min(2.0 * hi, top);
    if (!fits(hi)) {
      throw MoveRefused(std::string(r.deadline_s ? "the deadline " : "limits.max_duration_s = ") + fmt(top) +
                            " s is too short for the waypoints within the axes' limits, at any times",
                        std::nullopt, "velocity, acceleration or jerk");
    }
    lo = hi / 2.0;
  }
  for (int i = 0; i < 40 && hi - lo > 1e-4 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (fits(mid) ? hi : lo) = mid;
  }
  const double shortest = hi;
  double fixed_w = 0.0;
  for (const WaypointAxisInput& a : in) fixed_w += a.motor.standby_power_w + a.motor.constant_torque_nm;
  if (!(fixed_w > 0.0)) return lossless_auto_duration(r, deadline_bound);
  // To 1e-3 of the duration: the energy is flat at its minimum (1e-6 of it), and each step plans
  // the free times anew.
  return least_energy_duration(shortest, top, 1e-3, r, deadline_bound, energy_at);
}

// A move through timed waypoints: each axis's least-copper plan through its own targets at the
// shared times (profiles/waypoints.hpp), from rest to rest; without times, the times chosen for
// the least summed copper within the duration, or (`auto`) the duration too.
PlannedMove plan_waypoint_move(const config::Config& c, const Status& status, const MoveRequest& r,
                               double max_duration_s) {
  if (r.replace)
    throw MoveRefused("waypoints start from rest: not with replace (a moving axis is retargeted to one target)");
  if (r.kind && *r.kind != profiles::Kind::kOptimal) {
    throw MoveRefused("a move through waypoints is planned optimal (the least copper through them), not " +
                      std::string(profiles::to_string(*r.kind)));
  }
  if (r.timing || r.timing_mode) throw MoveRefused("a move through waypoints takes its times from them: no timing");
  const bool free_times = !r.waypoints.front().at_s;
  for (std::size_t j = 0; j < r.waypoints.size(); ++j) {
    if (r.waypoints[j].at_s.has_value() == free_times) {
      throw MoveRefused("waypoint " + std::to_string(j + 1) +
                        ": give at_s on every waypoint, or on none (the times then chosen within the duration)");
    }
  }
  const bool automatic = free_times && !r.duration_s;
  // Each step of the duration's search plans the free times anew (BFGS over them): bounded so that
  // the control socket is not held for seconds (16 waypoints of 4 jerk-limited axes take ~5 s).
  constexpr std::size_t kMaxAutoWaypoints = 8;
  if (automatic && r.waypoints.size() > kMaxAutoWaypoints) {
    throw MoveRefused("an auto duration with free times is searched for up to " + std::to_string(kMaxAutoWaypoints) +
                      " waypoints, not " + std::to_string(r.waypoints.size()) + "; give a duration");
  }
  if (r.deadline_s && !automatic)
    throw MoveRefused("a deadline goes with waypoints without times and an auto duration only");
  double end_s = 0.0;
  if (free_times) {
    end_s = r.duration_s.value_or(0.0);
  } else {
    end_s = *r.waypoints.back().at_s;
    if (r.duration_s && std::abs(*r.duration_s - end_s) > 1e-9 * end_s) {
      throw MoveRefused("duration " + fmt(*r.duration_s) + " s is not the last waypoint's time " + fmt(end_s) +
                        " s (give either)");
    }
  }
  if (!automatic && !(end_s <= max_duration_s)) {
    throw MoveRefused("the last waypoint at " + fmt(end_s) +
                      " s is above limits.max_duration_s = " + fmt(max_duration_s) + " s");
  }
  std::vector<WaypointAxisInput> in;
  for (PlannedAxis& p : named_axes(c, status, r)) {
    const config::AxisConfig& a = c.axes[p.index];
    p.timing = "waypoints";
    p.limits = planning_limits(a, r.limits);
    WaypointAxisInput x;
    x.motor = axis_motor(a);
    for (std::size_t j = 0; j < r.waypoints.size(); ++j) {
      const std::string where = "waypoint " + std::to_string(j + 1);
      const MoveRequest::Waypoint& q = r.waypoints[j];
      if (q.targets.size() != r.targets.size())
        throw MoveRefused(where + " names " + std::to_string(q.targets.size()) + " axes, the last " +
                          std::to_string(r.targets.size()) + ": every waypoint names every axis of the move");
      const auto t =
          std::find_if(q.targets.begin(), q.targets.end(), [&](const MoveTarget& m) { return m.axis == p.name; });
      if (t == q.targets.end()) throw MoveRefused(where + " has no target for axis '" + p.name + "'");
      const double at = r.relative ? p.start_rad + t->value_rad : t->value_rad;
      check_position(a, where + " at", at);
      x.waypoints.push_back({free_times ? (j + 1 == r.waypoints.size() ? end_s : 0.0) : *q.at_s, at - p.start_rad});
    }
    x.friction_rate_per_s = x.motor.inertia_kg_m2 > 0.0 ? x.motor.viscous_nm_s_rad / x.motor.inertia_kg_m2 : 0.0;
    x.planned = std::move(p);
    in.push_back(std::move(x));
  }
  PlannedMove out;
  if (automatic) end_s = auto_waypoint_end(in, r, max_duration_s, out.deadline_bound);
  out.duration_s = end_s;
  const std::vector<profiles::WaypointPlan> plans = waypoint_plans(in, free_times, end_s);
  std::vector<profiles::AxisMove> moves;
  for (std::size_t i = 0; i < in.size(); ++i) {
    PlannedAxis& p = in[i].planned;
    const config::AxisConfig& a = c.axes[p.index];
    const profiles::WaypointPlan& plan = plans[i];
    if (plan.result == profiles::WaypointResult::kInvalid)
      throw MoveRefused("the waypoints' times must increase from above 0 s, each a number");
    if (plan.result == profiles::WaypointResult::kInfeasible) {
      const std::size_t j = plan.binding_waypoint;
      const std::string limit = profiles::to_string(plan.binding_limit);
      const double shortest = end_s * plan.shortest_scale;
      throw MoveRefused("axis '" + p.name + "': waypoint " + std::to_string(j + 1) + " (at " + fmt(plan.times_s[j]) +
                            " s) is beyond its " + limit +
                            " limit; the same waypoints in the same proportions fit with the last at " + fmt(shortest) +
                            " s",
                        shortest, limit);
    }
    // Between waypoints the path may swing past them: it stays within the position limits too.
    const auto [lowest, highest] = position_span(plan.profile);
    if (p.start_rad + lowest < a.limits.position_min_rad || p.start_rad + highest > a.limits.position_max_rad) {
      throw MoveRefused("axis '" + p.name + "': between the waypoints the path reaches " +
                        fmt(p.start_rad + (p.start_rad + lowest < a.limits.position_min_rad ? lowest : highest)) +
                        " rad, outside its position limits " + fmt(a.limits.position_min_rad) + " .. " +
                        fmt(a.limits.position_max_rad) + " rad; add a waypoint or give more time");
    }
    p.plan.profile = plan.profile;
    moves.push_back({profiles::Kind::kOptimal, p.target_rad - p.start_rad, p.limits, in[i].motor});
    out.axes.push_back(std::move(p));
  }
  predict(c, moves, out);
  return out;
}

// The supplies the move's axes share: each one's predicted energy from their summed power; on a
// dc bus with stagger (the battery objective, cyclic axes, two or more of them in the move) each
// axis may take a shorter plan and start later within the move, so that one axis's braking feeds
// another's acceleration: a search over durations (down to 55 % of the move) and starts (early,
// centred, late), axis by axis, twice, kept when it lowers the supply's energy by 0.1 % or more.
// may_stagger: false never, true where the dc bus staggers, nothing: the request said (or the dc bus).
void plan_supplies(const config::Config& c, const std::vector<profiles::AxisMove>& moves, profiles::TimingMode mode,
                   std::optional<bool> may_stagger, PlannedMove& out) {
  for (std::size_t d = 0; d < c.dc_buses.size(); ++d) {
    const config::DcBusConfig& bus = c.dc_buses[d];
    PlannedSupply ps;
    ps.dc_bus = d;
    for (std::size_t k = 0; k < out.axes.size(); ++k) {
      if (c.axes[out.axes[k].index].dc_bus == d) ps.axes.push_back(k);
    }
    if (ps.axes.empty()) continue;
    const profiles::Supply supply{bus.regen_efficiency, bus.motoring_efficiency, bus.brake_resistor};
    const double T = out.duration_s;
    std::vector<profiles::Motor> motors;
    std::vector<profiles::SupplyAxis> in;
    motors.reserve(ps.axes.size());
    for (const std::size_t k : ps.axes) motors.push_back(axis_motor(c.axes[out.axes[k].index]));
    for (std::size_t m = 0; m < ps.axes.size(); ++m) in.push_back({&out.axes[ps.axes[m]].plan.profile, &motors[m]});
    bool can_stagger =
        may_stagger.value_or(bus.stagger) && ps.axes.size() >= 2 && moves.size() == out.axes.size() && T > 0.0;
    for (const std::size_t k : ps.axes) {
      const config::AxisConfig& a = c.axes[out.axes[k].index];
      can_stagger = can_stagger && a.mode != drives::StreamMode::kPp &&
                    moves[k].motor.objective == profiles::Objective::kBattery && moves[k].theta_rad != 0.0;
    }
    if (can_stagger) {
      // Each axis's candidates: a plan and its start; the first is the plan over the whole move.
      struct Option {
        profiles::Profile profile;
        double start_s = 0.0;
      };
      std::vector<std::vector<Option>> options(ps.axes.size());
      for (std::size_t m = 0; m < ps.axes.size(); ++m) {
        const std::size_t k = ps.axes[m];
        options[m].push_back({out.axes[k].plan.profile, 0.0});
        for (const double share : {0.85, 0.7, 0.55}) {
          profiles::Profile p;
          try {
            const std::array<profiles::AxisMove, 1> one{moves[k]};
            p = profiles::plan_axes(one, share * T, mode).plans.front().profile;
          } catch (const std::exception&) {
            continue;  // infeasible that short: not a candidate
          }
          if (predicted_peak_current_a(p, motors[m]) > c.axes[out.axes[k].index].limits.current_a) continue;
          for (const double at : {0.0, 0.5, 1.0}) {
            const double start_s = at * (T - p.duration());
            const profiles::Profile shifted = p.within(start_s, T);
            if (shifted.duration() > 0.0) options[m].push_back({shifted, start_s});
          }
        }
      }
      std::vector<std::size_t> pick(ps.axes.size(), 0);
      auto cost = [&] {
        std::vector<profiles::SupplyAxis> x;
        for (std::size_t m = 0; m < pick.size(); ++m) x.push_back({&options[m][pick[m]].profile, &motors[m]});
        return profiles::supply_energy(x, supply, T, 400).battery_j;
      };
      const double together = cost();
      double best = together;
      for (int pass = 0; pass < 2; ++pass) {
        for (std::size_t m = 0; m < pick.size(); ++m) {
          std::size_t keep = pick[m];
          for (std::size_t o = 0; o < options[m].size(); ++o) {
            pick[m] = o;
            if (const double e = cost(); e < best) {
              best = e;
              keep = o;
            }
          }
          pick[m] = keep;
        }
      }
      if (best < together * (1.0 - 1e-3)) {
        ps.together_battery_j = profiles::supply_energy(in, supply, T).battery_j;  // before they change
        for (std::size_t m = 0; m < pick.size(); ++m) {
          PlannedAxis& p = out.axes[ps.axes[m]];
          const Option& o = options[m][pick[m]];
          p.plan.profile = o.profile;
          p.start_offset_s = o.start_s;
          p.predicted = profiles::energy(p.plan.profile, motors[m]);
          p.peak_current_a = predicted_peak_current_a(p.plan.profile, motors[m]);
        }
        ps.staggered = true;
      }
    }
    ps.predicted = profiles::supply_energy(in, supply, T);
    if (!ps.staggered) ps.together_battery_j = ps.predicted.battery_j;
    out.supplies.push_back(std::move(ps));
  }
}

}  // namespace

std::vector<std::string> looser_limits(const config::AxisConfig& a, const profiles::Limits& t) {
  std::vector<std::string> out;
  const auto check = [&out](const char* what, double requested, double own, const char* unit) {
    if (std::isfinite(requested) && requested > own) {
      out.push_back(std::string(what) + " " + fmt(requested) + " " + unit + " is looser than the axis's " + fmt(own) +
                    " " + unit + ", which applies");
    }
  };
  check("velocity", t.velocity, a.limits.motion.velocity, "rad/s");
  check("acceleration", t.acceleration, a.limits.motion.acceleration, "rad/s²");
  check("jerk", t.jerk, a.limits.motion.jerk, "rad/s³");
  return out;
}

void check_velocity(const config::Config& c, const Status& status, std::size_t i, double v) {
  const config::AxisConfig& a = c.axes[i];
  if (status.axes[i].bus != BusState::kUp) {
    throw MoveRefused(c.bus_of(a).interface + " is " + std::string(to_string(status.axes[i].bus)) +
                      ": no velocity command until it returns (axis '" + a.name + "')");
  }
  check_ready(a, status.axes[i], true);
  if (a.mode == drives::StreamMode::kPp) {
    throw MoveRefused("axis '" + a.name +
                      "' runs in mode pp: its drive's generator takes targets, not velocity commands; use csp or csv");
  }
  const double limit = planning_limits(a, {}).velocity;
  if (!std::isfinite(v) || std::abs(v) > limit) {
    throw MoveRefused(
        "axis '" + a.name + "': velocity " + fmt(v) + " rad/s is beyond its limit " + fmt(limit) + " rad/s",
        std::nullopt, "velocity");
  }
}

namespace {

// The drive's ramp from rest to velocity v at acceleration a and jerk j (or back): how long it
// takes, as its jerk-limited generator runs it (without a constant acceleration where v < a²/j).
double ramp_s(double v, double a, double j) {
  if (!std::isfinite(j)) return v / a;
  return v >= a * a / j ? v / a + a / j : 2.0 * std::sqrt(v / j);
}

}  // namespace

PlannedAxis::DriveProfile drive_profile(const config::AxisConfig& a, const profiles::Profile& plan) {
  const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
  const double theta = std::abs(plan.theta()) * inc_per_rad, T = plan.duration();
  constexpr double kMax = 4294967295.0;
  PlannedAxis::DriveProfile d;
  const bool s_curve = config::runs_on_profile_jerk(plan.kind());
  const std::string what = s_curve ? "S-curve" : "trapezoid";
  // The velocity in the drive's integer; no faster than a ramp straight up and down allows.
  double v = std::round(plan.peak_velocity() * inc_per_rad);
  if (v * T > 2.0 * theta) v = std::floor(2.0 * theta / T);
  auto refuse = [&](const std::string& why, const char* hint = "move further or faster") {
    throw MoveRefused("axis '" + a.name + "': its drive's " + what + " (0x6081 " + fmt(v) + " increments/s" + why +
                      ") does not fit the drive's 32-bit integers for this move; " + hint);
  };
  if (!(v >= 1.0) || !(v <= kMax) || !(v * T > theta)) refuse("");
  const double ramp = T - theta / v;  // each ramp's duration, at v, for the move to end at T
  double acc = 0.0, jerk = std::numeric_limits<double>::infinity();
  if (!s_curve) {
    // The trapezoid at velocity v that covers θ in T accelerates for T − θ/v: a = v²/(vT − θ).
    acc = std::round(v / ramp);
  } else {
    // The S-curve's ramp lasts v/a + a/j: the plan's jerk (at least what a ramp without a
    // constant acceleration needs, 4v/ramp²), then the acceleration that makes it `ramp` long.
    jerk = std::ceil(std::max(plan.peak_jerk() * inc_per_rad, 4.0 * v / (ramp * ramp)));
    if (!(jerk <= kMax)) refuse(", 0x60A4 " + fmt(jerk) + " increments/s³", "set a lower limits.jerk, or move slower");
    const double c = ramp * jerk;
    acc = std::max(1.0, std::round((c - std::sqrt(std::max(0.0, c * c - 4.0 * v * jerk))) / 2.0));
    // The jerk again for that integer acceleration (the ramp's v/a part is fixed now), no lower
    // than what reaches it (a² ≤ v·j).
    if (ramp > v / acc) jerk = std::round(acc / (ramp - v / acc));
    jerk = std::max(jerk, std::ceil(acc * acc / v));
    if (!(jerk <= kMax)) refuse(", 0x60A4 " + fmt(jerk) + " increments/s³", "set a lower limits.jerk, or move slower");
    d.jerk = static_cast<std::uint32_t>(jerk);
  }
  acc = std::max(1.0, acc);
  if (!(acc <= kMax)) refuse(", 0x6083 " + fmt(acc) + " increments/s²");
  d.velocity = static_cast<std::uint32_t>(v);
  d.acceleration = d.deceleration = static_cast<std::uint32_t>(acc);
  d.duration_s = theta == 0.0 ? 0.0 : theta / v + ramp_s(v, acc, jerk);
  return d;
}

namespace {

// mode pp: what the drive's generator can run is one trapezoid to a target, from rest.
void check_profile_position(const config::Config& c, const Status& status, const MoveRequest& r) {
  for (const MoveTarget& t : r.targets) {
    const std::size_t i = find_axis(c, t.axis);
    const config::AxisConfig& a = c.axes[i];
    if (a.mode != drives::StreamMode::kPp) continue;
    const std::string who = "axis '" + a.name + "' runs in mode pp: ";
    if (!r.waypoints.empty())
      throw MoveRefused(who + "its drive's own generator runs one trapezoid to a target; waypoints need csp or csv");
    if (r.replace)
      throw MoveRefused(who +
                        "its drive's generator takes a move from rest only; a retarget (replace) needs csp or csv");
    const profiles::Kind kind = r.kind.value_or(a.profile);
    if (kind != profiles::Kind::kTrapezoid && !config::runs_on_profile_jerk(kind)) {
      throw MoveRefused(who +
                        "its drive's own generator runs a trapezoid (0x6081, 0x6083, 0x6084) or, on its "
                        "jerk-limited ramp (0x6086, 0x60A4), an s-curve or a quadratic-spline; not " +
                        std::string(profiles::to_string(kind)));
    }
    if (config::runs_on_profile_jerk(kind) && a.profile_jerk_subs == 0) {
      throw MoveRefused(who +
                        "its drive has no profile jerk (a writable 0x6086 and 0x60A4 in its EDS), so its "
                        "generator runs trapezoids only; not " +
                        std::string(profiles::to_string(kind)));
    }
    if (status.axes[i].phase == Phase::kMoving || status.axes[i].phase == Phase::kSettling)
      throw MoveRefused(who + "its drive's generator takes a move from rest only; it is " +
                        std::string(to_string(status.axes[i].phase)));
  }
}

}  // namespace

PlannedMove plan_move(const config::Config& c, const Status& status, const MoveRequest& request) {
  const double max_duration_s = check_request(c, request);
  check_profile_position(c, status, request);
  if (!request.waypoints.empty()) return plan_waypoint_move(c, status, request, max_duration_s);
  MoveRequest r = request;
  for (const MoveTarget& t : r.targets) r.replace = r.replace || status.axes[find_axis(c, t.axis)].jogging;
  if (r.replace) {
    PlannedMove out = plan_replace(c, status, r, max_duration_s);
    std::vector<profiles::AxisMove> moves;
    for (const PlannedAxis& p : out.axes) {
      const config::AxisConfig& a = c.axes[p.index];
      moves.push_back({profiles::Kind::kOptimal, p.target_rad - p.start_rad, p.limits, axis_motor(a)});
    }
    predict(c, moves, out);
    plan_supplies(c, moves, profiles::TimingMode::kOptimal, false, out);
    return out;
  }
  PlannedMove out;
  std::vector<profiles::AxisMove> moves;
  for (PlannedAxis& p : named_axes(c, status, r)) {
    const config::AxisConfig& a = c.axes[p.index];
    moves.push_back(
        {r.kind.value_or(a.profile), p.target_rad - p.start_rad, planning_limits(a, r.limits), axis_motor(a)});
    out.axes.push_back(std::move(p));
  }
  // Axes of one move share the timing mode of the first (the request's, or the first axis's).
  const profiles::TimingMode mode = r.timing_mode.value_or(c.axes[out.axes.front().index].timing);
  plan_profiles(r, moves, mode, out);
  if (!(out.duration_s <= max_duration_s)) {
    throw MoveRefused("the energy-optimal duration " + fmt(out.duration_s) + " s is above limits.max_duration_s = " +
                      fmt(max_duration_s) + " s; give a duration or a deadline");
  }
  predict(c, moves, out);
  // An explicit timing is the caller's: its axes stay over the whole move.
  plan_supplies(c, moves, mode, r.timing ? std::optional<bool>(false) : r.stagger, out);
  for (PlannedAxis& p : out.axes) {
    const config::AxisConfig& a = c.axes[p.index];
    if (a.mode == drives::StreamMode::kPp && p.target_rad != p.start_rad) {
      p.drive_profile = drive_profile(a, p.plan.profile);
      if (!a.pdo_layout.rpdo_target) {  // checked to fit 32 bits with the target
        const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
        p.drive_profile->target = static_cast<std::int32_t>(std::lround(p.target_rad * inc_per_rad));
      }
    }
  }
  return out;
}

Command move_command(const PlannedMove& move, std::uint32_t move_id) {
  Command c;
  c.type = Command::Type::kMove;
  c.move_id = move_id;
  c.replace = move.replace;
  c.duration_s = move.duration_s;
  for (const PlannedAxis& p : move.axes) {
    c.axes |= AxisMask{1} << p.index;
    c.profiles[p.index] = p.plan.profile;
    c.target_rad[p.index] = p.target_rad;
    c.limits[p.index] = p.limits;
  }
  return c;
}

}  // namespace joule::daemon
