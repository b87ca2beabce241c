// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/planner.hpp"
#include "joule/canopen/hex.hpp"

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

void check_ready(const config::AxisConfig& a, const AxisStatus& s) {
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
  if (s.phase != Phase::kHolding)
    throw MoveRefused("axis '" + a.name + "' is " + std::string(to_string(s.phase)) + " (move " +
                      std::to_string(s.move_id) + "); moves are refused, not queued");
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

// One axis of the move: ready, its target within what the drive and the limits allow.
PlannedAxis plan_axis(const config::Config& c, const Status& status, const MoveRequest& r, const MoveTarget& t,
                      std::size_t i) {
  const config::AxisConfig& a = c.axes[i];
  if (status.axes[i].bus != BusState::kUp) {
    throw MoveRefused(c.bus_of(a).interface + " is " + std::string(to_string(status.axes[i].bus)) +
                      ": no move until it returns (axis '" + a.name + "')");
  }
  check_ready(a, status.axes[i]);
  if (!std::isfinite(t.value_rad)) throw MoveRefused("axis '" + a.name + "': the target is not a number");
  PlannedAxis p;
  p.index = i;
  p.name = a.name;
  p.node = static_cast<canopen::NodeId>(a.node);
  p.start_rad = status.axes[i].reference_rad;
  p.target_rad = r.relative ? p.start_rad + t.value_rad : t.value_rad;
  const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
  if (!(std::abs(p.target_rad * inc_per_rad) < 2147483647.0)) {
    throw MoveRefused("axis '" + a.name + "': target " + fmt(p.target_rad) +
                      " rad does not fit the drive's 32-bit position (" + fmt(2147483647.0 / inc_per_rad) +
                      " rad at most)");
  }
  if (p.target_rad < a.limits.position_min_rad || p.target_rad > a.limits.position_max_rad) {
    throw MoveRefused("axis '" + a.name + "': target " + fmt(p.target_rad) + " rad is outside its position limits " +
                      fmt(a.limits.position_min_rad) + " .. " + fmt(a.limits.position_max_rad) + " rad");
  }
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
    for (double v : {p.predicted.copper_j, p.predicted.electrical_j, p.predicted.total_j()}) {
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

PlannedMove plan_move(const config::Config& c, const Status& status, const MoveRequest& r) {
  const double max_duration_s = check_request(c, r);
  PlannedMove out;
  std::set<std::size_t> seen;
  std::vector<profiles::AxisMove> moves;
  for (const MoveTarget& t : r.targets) {
    const std::size_t i = find_axis(c, t.axis);
    if (!seen.insert(i).second) throw MoveRefused("axis '" + t.axis + "' is named twice");
    const config::AxisConfig& a = c.axes[i];
    PlannedAxis p = plan_axis(c, status, r, t, i);
    p.looser_limits = looser_limits(a, r.limits);
    moves.push_back(
        {r.kind.value_or(a.profile), p.target_rad - p.start_rad, planning_limits(a, r.limits), axis_motor(a)});
    out.axes.push_back(std::move(p));
  }
  // Axes of one move share the timing mode of the first (the request's, or the first axis's).
  plan_profiles(r, moves, r.timing_mode.value_or(c.axes[out.axes.front().index].timing), out);
  if (!(out.duration_s <= max_duration_s)) {
    throw MoveRefused("the energy-optimal duration " + fmt(out.duration_s) + " s is above limits.max_duration_s = " +
                      fmt(max_duration_s) + " s; give a duration or a deadline");
  }
  predict(c, moves, out);
  return out;
}

Command move_command(const PlannedMove& move, std::uint32_t move_id) {
  Command c;
  c.type = Command::Type::kMove;
  c.move_id = move_id;
  for (const PlannedAxis& p : move.axes) {
    c.axes |= AxisMask{1} << p.index;
    c.profiles[p.index] = p.plan.profile;
  }
  return c;
}

}  // namespace joule::daemon
