// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/plan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "battery_shape.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/scalar_search.hpp"
#include "timing_search.hpp"

namespace joule::profiles {
namespace {

using detail::kInf;
using detail::NormLimits;
using detail::Weights;

// A plan's timing is solved to rounding; a peak may land this far (relative) above its limit.
constexpr double kLimitSlack = 1e-10;

NormLimits normalise(const Limits& l, double theta, double T) noexcept {
  const double th = std::abs(theta);
  return {l.velocity * T / th, l.acceleration * T * T / th, l.jerk * T * T * T / th};
}

// Whether the motor's objective is the battery's at other than ideal efficiencies: then the
// energy is no quadratic of the profile and every timing is costed from its profile.
bool battery_not_quadratic(const std::optional<Motor>& motor) noexcept {
  return motor && motor->objective == Objective::kBattery &&
         (motor->regen_efficiency < 1.0 || motor->motoring_efficiency < 1.0) && motor->resistance_ohm > 0.0;
}

// The viscous friction the objective weighs: b itself for the copper; for the battery at ideal
// efficiencies, copper plus friction work, r/K²·b²∫ω² + b∫ω² = r/K²·(b² + b K²/r)∫ω².
double weighed_viscous(const Motor& m) noexcept {
  const double b = m.viscous_nm_s_rad;
  if (m.objective != Objective::kBattery || !(m.resistance_ohm > 0.0) || !(b > 0.0)) return b;
  const double K = m.torque_constant_nm_a;
  return std::sqrt(b * b + b * K * K / m.resistance_ohm);
}

Weights weights_for(const std::optional<Motor>& motor, double T) noexcept {
  if (!motor) return {};
  const double J = motor->inertia_kg_m2, b = weighed_viscous(*motor);
  Weights w{J * J / (T * T * T), b * b / T};
  if (w.acc == 0.0 && w.vel == 0.0) return {};
  return w;
}

// The battery's energy of a kind at a timing, for the timing search (the move's own θ, T, motor).
class BatteryCost final : public detail::TimingCost {
 public:
  BatteryCost(const Motor& motor, double theta, double T) : motor_(motor), theta_(theta), T_(T) {}
  double of(Kind kind, const Timing& t) const noexcept override {
    try {
      return energy(make_profile(kind, t, theta_, T_), motor_).battery_j;
    } catch (const std::invalid_argument&) {  // a search's step just past its interval's edge
      return std::numeric_limits<double>::max();
    }
  }

 private:
  const Motor& motor_;
  double theta_, T_;
};

// κ = bT/J of the motor (the inertia and the viscous friction both at the motor, so the gear
// cancels); 0 without a motor or friction, kMaxRate for a motor without inertia.
double viscous_rate(const std::optional<Motor>& motor, double T) noexcept {
  if (!motor || !(motor->viscous_nm_s_rad > 0.0)) return 0.0;
  if (!(motor->inertia_kg_m2 > 0.0)) return kMaxRate;
  return std::min(kMaxRate, weighed_viscous(*motor) * T / motor->inertia_kg_m2);
}

std::string fmt(double v) { return format_number(v); }

void check_inputs(double theta, double T, const Limits& limits, const std::optional<Motor>& motor) {
  if (std::string e = validate_move(theta, T); !e.empty()) throw std::invalid_argument(e);
  auto check = [](const char* name, double v) {
    if (!(v > 0.0)) throw std::invalid_argument(std::string("limit ") + name + " = " + fmt(v) + " must be > 0");
  };
  check("velocity", limits.velocity);
  check("acceleration", limits.acceleration);
  check("jerk", limits.jerk);
  if (motor) {
    if (std::string e = motor->validate(); !e.empty()) throw std::invalid_argument(e);
  }
}

bool steps_acceleration(Kind kind) noexcept { return kind == Kind::kParabolic || kind == Kind::kTrapezoid; }

Profile build(Kind kind, const Timing& t, double theta, double T) noexcept {
  std::array<Piece, kMaxSegments> pieces{};
  const std::size_t n = paper_shape(kind, t, pieces);
  return Profile::from_shape(kind, t, std::span(pieces.data(), n), theta, T);
}

Profile build(const OptimalShape& s, double theta, double T) noexcept {
  return Profile::from_shape(Kind::kOptimal, s.timing, std::span(s.pieces.data(), s.count), theta, T);
}

bool within_limits(Kind kind, const Timing& t, const NormLimits& lim) noexcept {
  return detail::worst_ratio(kind, t, lim) <= 1.0 + kLimitSlack;
}

// The quadratic spline's shortest duration: half-phase t1 = max(v/A, √(v/J)), T = 2t1 + θ/v,
// decreasing in the peak velocity v up to V or to where the cruise vanishes (v·t1 = θ/2).
double spline_minimum(double th, const Limits& l) noexcept {
  const double v_a = l.has_acceleration() ? std::sqrt(th * l.acceleration / 2.0) : kInf;
  const double v_j = l.has_jerk() ? std::pow(th * std::sqrt(l.jerk) / 2.0, 2.0 / 3.0) : kInf;
  const double v = std::min({l.velocity, v_a, v_j});
  if (std::isinf(v)) return 0.0;
  const double t1 =
      std::max(l.has_acceleration() ? v / l.acceleration : 0.0, l.has_jerk() ? std::sqrt(v / l.jerk) : 0.0);
  return 2.0 * t1 + th / v;
}

// The shortest duration at which a fixed timing meets each limit (its peaks scale as θ/T^k), and
// the largest of them.
struct TimingMinimum {
  double velocity_s = 0.0, acceleration_s = 0.0, jerk_s = 0.0;
  double longest() const noexcept { return std::max({velocity_s, acceleration_s, jerk_s}); }
};
TimingMinimum timing_minimum(Kind kind, const Timing& t, double th, const Limits& l) noexcept {
  const detail::Peaks p = detail::peaks(kind, t);
  return {l.has_velocity() ? p.v * th / l.velocity : 0.0,
          l.has_acceleration() ? std::sqrt(p.a * th / l.acceleration) : 0.0,
          l.has_jerk() ? std::cbrt(p.j * th / l.jerk) : 0.0};
}

// The paper's timing at duration T meets the limits for T >= this.
double paper_minimum(Kind kind, double th, const Limits& l) noexcept {
  return timing_minimum(kind, kind == Kind::kParabolic ? Timing{} : paper_timing(kind), th, l).longest();
}

// The shortest duration of the kind. Closed forms where the family has one; the S- and AS-curve
// by bisection in T of their closed-form feasibility (monotone: normalised limits grow with T),
// bounded to 200 steps. Infinite where no duration helps.
double shortest(Kind kind, double th, const Limits& l, TimingMode mode) noexcept {
  if (th == 0.0) return 0.0;
  if (steps_acceleration(kind) && l.has_jerk()) return kInf;
  if (mode == TimingMode::kPaper && kind != Kind::kOptimal) return paper_minimum(kind, th, l);
  switch (kind) {
    case Kind::kOptimal: return time_optimal_duration(th, l);
    case Kind::kParabolic: return paper_minimum(kind, th, l);
    case Kind::kTrapezoid: return time_optimal_duration(th, {l.velocity, l.acceleration, kInf});
    case Kind::kQuadraticSpline: return spline_minimum(th, l);
    case Kind::kSCurve:
    case Kind::kAsCurve: break;
  }
  double lo = time_optimal_duration(th, l);
  double hi = std::max(lo, 1e-300) * 2.0;
  int steps = 0;
  while (!detail::any_timing(kind, normalise(l, th, hi))) {
    lo = hi;
    hi *= 2.0;
    if (++steps > 200 || std::isinf(hi)) return kInf;
  }
  for (int i = 0; i < 200 && hi - lo > 2e-16 * hi; ++i) {
    const double mid = lo > 0.0 ? std::sqrt(lo * hi) : hi / 2.0;
    (detail::any_timing(kind, normalise(l, th, mid)) ? hi : lo) = mid;
  }
  return hi;
}

// "a", "a and b", "a, b and c".
std::string join_names(const std::array<const char*, 3>& names, int count) {
  std::string out;
  for (int i = 0; i < count; ++i)
    out += (i == 0 ? "" : i + 1 == count ? " and " : ", ") + std::string(names[static_cast<std::size_t>(i)]);
  return out;
}

// Limits whose removal shortens the minimum: the ones that bind there.
std::string binding_at_minimum(Kind kind, double th, const Limits& l, TimingMode mode, double t_min) {
  std::array<const char*, 3> names{};
  int count = 0;
  auto add = [&](const char* name, Limits without) {
    if (shortest(kind, th, without, mode) < t_min * (1.0 - 1e-9)) names[static_cast<std::size_t>(count++)] = name;
  };
  if (l.has_velocity()) add("velocity", {kInf, l.acceleration, l.jerk});
  if (l.has_acceleration()) add("acceleration", {l.velocity, kInf, l.jerk});
  if (l.has_jerk()) add("jerk", {l.velocity, l.acceleration, kInf});
  if (count == 0) return l.has_jerk() ? "jerk" : l.has_acceleration() ? "acceleration" : "velocity";
  return join_names(names, count);
}

[[noreturn]] void throw_infeasible(Kind kind, double theta, double T, const Limits& limits, TimingMode mode) {
  const MinimumDuration min = minimum_duration(kind, theta, limits, mode);
  std::string what = std::string(to_string(kind)) + ": a move of " + fmt(theta) + " rad in " + fmt(T) + " s";
  if (std::isinf(min.duration_s)) {
    what += " is impossible under the " + min.binding_limit + " limit at any duration";
    if (steps_acceleration(kind) && limits.has_jerk()) {
      what += " (its acceleration steps, so its jerk is unbounded; use s-curve, quadratic-spline or optimal)";
    }
  } else {
    what += " exceeds the " + min.binding_limit +
            (min.binding_limit.find(" and ") == std::string::npos ? " limit" : " limits") +
            "; the shortest feasible duration is " + fmt(min.duration_s) + " s";
  }
  throw InfeasibleMove(what, min.binding_limit, min.duration_s);
}

// A feasible timing of a paper kind at a duration just above its minimum, for a T the solver
// refused only by rounding: the shape is feasible at any longer duration (peaks scale as 1/T^k).
detail::TimingResult frontier_timing(Kind kind, double th, const Limits& limits, double t_min,
                                     const Weights& w) noexcept {
  for (double rel = 1e-15; rel <= 1e-9; rel *= 10.0) {
    const NormLimits lim = normalise(limits, th, t_min * (1.0 + rel));
    const detail::TimingResult r = detail::best_timing(kind, lim, w);
    if (r.feasible && within_limits(kind, r.timing, lim)) return r;
  }
  return {};
}

unsigned binding_notes(const Profile& p, const Limits& l) noexcept {
  unsigned out = 0;
  auto binds = [](double value, double limit) { return std::isfinite(limit) && value >= limit * (1.0 - 1e-7); };
  if (binds(p.peak_velocity(), l.velocity)) out |= Plan::kVelocityBinds;
  if (binds(p.peak_acceleration(), l.acceleration)) out |= Plan::kAccelerationBinds;
  if (binds(p.peak_jerk(), l.jerk)) out |= Plan::kJerkBinds;
  return out;
}

}  // namespace

InfeasibleMove::InfeasibleMove(const std::string& what, std::string binding_limit, double minimum_duration_s)
    : std::invalid_argument(what), binding_(std::move(binding_limit)), minimum_duration_(minimum_duration_s) {}

std::string Plan::note() const {
  std::string out;
  auto add = [&out](const char* text) { out += (out.empty() ? "" : "; ") + std::string(text); };
  if (notes & kZeroMove) add("zero move: nothing moves");
  if (notes & kViscousNotInShape) {
    add("the friction-aware arc structure does not fit these limits (mostly just above the shortest duration): the "
        "shape is the frictionless optimum (viscous friction is in the energy, not in the shape)");
  }
  if (notes & kPaperTiming) add("the paper's published timing");
  if (notes & kBatteryObjective) add("objective battery: the energy drawn from the supply, not the copper alone");
  if (notes & kBatteryRefined) {
    add("the shape is the battery's own: the least battery energy over 20 segments of linear acceleration, from the "
        "best of optimal's friction family and the kinds' families");
  } else if (notes & kBatteryShapeInFamily) {
    add((notes & kBatteryKindShape)
            ? "the shape is the least battery energy of optimal's friction family and the kinds' families: this kind's "
              "(the exact battery optimum at these efficiencies is not yet planned)"
            : "the shape is the least battery energy of optimal's friction family and the kinds' families: the "
              "friction "
              "family's (the exact battery optimum at these efficiencies is not yet planned)");
  }
  if (notes & kJerkTimeFromLimit) add("x1 is the shortest jerk time the jerk limit allows");
  if (notes & kJerkTimeAtFloor) {
    add("x1 held at the paper's floor 0.01: without a jerk limit the energy falls toward the trapezoid's as x1 -> 0");
  }
  std::array<const char*, 3> names{};
  int count = 0;
  if (notes & kVelocityBinds) names[static_cast<std::size_t>(count++)] = "velocity";
  if (notes & kAccelerationBinds) names[static_cast<std::size_t>(count++)] = "acceleration";
  if (notes & kJerkBinds) names[static_cast<std::size_t>(count++)] = "jerk";
  if (count > 0) add(("the " + join_names(names, count) + (count > 1 ? " limits bind" : " limit binds")).c_str());
  return out;
}

namespace {
Plan plan_move_impl(Kind kind, double theta, double T, const Limits& limits, const std::optional<Motor>& motor,
                    TimingMode mode, bool refine);
}  // namespace

Plan plan_move(Kind kind, double theta, double T, const Limits& limits, const std::optional<Motor>& motor,
               TimingMode mode) {
  return plan_move_impl(kind, theta, T, limits, motor, mode, true);
}

namespace {

// `refine`: the battery's own shape (battery_shape.hpp) for optimal below ideal efficiencies; the
// duration search goes without it and refines at the duration it chose.
Plan plan_move_impl(Kind kind, double theta, double T, const Limits& limits, const std::optional<Motor>& motor,
                    TimingMode mode, bool refine) {
  check_inputs(theta, T, limits, motor);
  Plan plan;
  if (theta == 0.0) {
    // Nothing moves; keep the unconstrained optimal timing so the shape is still described.
    if (kind == Kind::kOptimal) {
      plan.profile = build(solve_optimal_shape(kInf, kInf, kInf), 0.0, T);
    } else {
      const Timing t = kind == Kind::kParabolic     ? Timing{}
                       : mode == TimingMode::kPaper ? paper_timing(kind)
                                                    : detail::best_timing(kind, {}, {}).timing;
      plan.profile = build(kind, t, 0.0, T);
    }
    plan.notes = Plan::kZeroMove;
    return plan;
  }
  const double th = std::abs(theta);
  const NormLimits lim = normalise(limits, theta, T);
  if (kind == Kind::kOptimal) {
    // With viscous friction the shape minimises the copper loss of J·α + b·ω: its rate κ = bT/J
    // (for the battery at ideal efficiencies, the friction work weighs in too).
    double kappa = viscous_rate(motor, T);
    if (battery_not_quadratic(motor)) {
      // The battery at real efficiencies: the least-energy shape of that family, over its rate.
      auto cost = [&](double u) {
        const double k = std::expm1(u);
        const OptimalShape f =
            k > 0.0 ? solve_friction_optimal_shape(lim.v, lim.a, lim.j, k) : solve_optimal_shape(lim.v, lim.a, lim.j);
        return f.feasible ? energy(build(f, theta, T), *motor).battery_j : std::numeric_limits<double>::max();
      };
      kappa = std::expm1(minimize_bracketed(cost, 0.0, std::log1p(kMaxRate), 1e-6).x);
      if (!(cost(std::log1p(kappa)) <= cost(0.0))) kappa = 0.0;
      plan.notes |= Plan::kBatteryShapeInFamily;
    }
    OptimalShape s = kappa > 0.0 ? solve_friction_optimal_shape(lim.v, lim.a, lim.j, kappa)
                                 : solve_optimal_shape(lim.v, lim.a, lim.j);
    if (!s.feasible && kappa > 0.0) {
      s = solve_optimal_shape(lim.v, lim.a, lim.j);
      if (s.feasible) plan.notes |= Plan::kViscousNotInShape;
    }
    if (!s.feasible && T >= time_optimal_duration(th, limits)) {
      s = time_optimal_shape(th, limits);
      if (kappa > 0.0) plan.notes |= Plan::kViscousNotInShape;
    }
    if (!s.feasible) throw_infeasible(kind, theta, T, limits, mode);
    plan.profile = build(s, theta, T);
    if (battery_not_quadratic(motor)) {
      // Braking that gives back less than it took favours other shapes (asymmetric ones, a short
      // acceleration): the least battery energy of the kinds' families at their battery timings
      // is taken where it is lower. One level: the kinds never come back here.
      double best = energy(plan.profile, *motor).battery_j;
      for (Kind k : {Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve}) {
        try {
          const Plan other = plan_move_impl(k, theta, T, limits, motor, mode, false);
          const double e = energy(other.profile, *motor).battery_j;
          if (e < best) {
            best = e;
            plan.profile = other.profile;
            plan.notes = (plan.notes & ~(Plan::kJerkTimeFromLimit | Plan::kJerkTimeAtFloor)) |
                         (other.notes & (Plan::kJerkTimeFromLimit | Plan::kJerkTimeAtFloor)) | Plan::kBatteryKindShape;
          }
        } catch (const InfeasibleMove&) {  // that family cannot meet these limits: not a candidate
        }
      }
      // Then the battery's own shape, from the best of those.
      if (refine) {
        if (const std::optional<Profile> own = detail::refine_battery_shape(plan.profile, *motor, limits)) {
          plan.profile = *own;
          plan.notes = (plan.notes & ~(Plan::kBatteryKindShape | Plan::kJerkTimeFromLimit | Plan::kJerkTimeAtFloor)) |
                       Plan::kBatteryRefined;
        }
      }
    }
  } else if (mode == TimingMode::kPaper && kind != Kind::kParabolic) {
    const Timing t = paper_timing(kind);
    if (!within_limits(kind, t, lim) && T < paper_minimum(kind, th, limits))
      throw_infeasible(kind, theta, T, limits, mode);
    plan.profile = build(kind, t, theta, T);
    plan.notes |= Plan::kPaperTiming;
  } else {
    Weights w = weights_for(motor, T);
    std::optional<BatteryCost> battery;
    if (battery_not_quadratic(motor)) w.cost = &battery.emplace(*motor, theta, T);
    detail::TimingResult r = detail::best_timing(kind, lim, w);
    if (!r.feasible || !within_limits(kind, r.timing, lim)) {
      const double t_min = shortest(kind, th, limits, mode);
      r = T >= t_min ? frontier_timing(kind, th, limits, t_min, w) : detail::TimingResult{};
      if (!r.feasible) throw_infeasible(kind, theta, T, limits, mode);
    }
    plan.profile = build(kind, r.timing, theta, T);
    if (kind == Kind::kSCurve || kind == Kind::kAsCurve) {
      plan.notes |= limits.has_jerk() ? Plan::kJerkTimeFromLimit : Plan::kJerkTimeAtFloor;
    }
  }
  plan.notes |= binding_notes(plan.profile, limits);
  if (motor && motor->objective == Objective::kBattery) plan.notes |= Plan::kBatteryObjective;
  return plan;
}

}  // namespace

Plan plan_move(Kind kind, const Timing& timing, double theta, double T, const Limits& limits) {
  check_inputs(theta, T, limits, std::nullopt);
  if (std::string e = validate(kind, timing); !e.empty()) throw std::invalid_argument(e);
  Plan plan;
  if (kind == Kind::kOptimal) return plan_move(kind, theta, T, limits);
  plan.profile = make_profile(kind, timing, theta, T);
  if (theta != 0.0 && !within_limits(kind, timing, normalise(limits, theta, T))) {
    // Explicit timing: the shortest duration is that of this timing.
    const TimingMinimum m = timing_minimum(kind, timing, std::abs(theta), limits);
    const double tmin = m.longest();
    const char* binding = tmin == m.velocity_s ? "velocity" : tmin == m.acceleration_s ? "acceleration" : "jerk";
    std::string what = std::string(to_string(kind)) + " with this timing: a move of " + fmt(theta) + " rad in " +
                       fmt(T) + " s exceeds the " + binding + " limit";
    what += std::isinf(tmin) ? " at any duration" : "; the shortest feasible duration is " + fmt(tmin) + " s";
    throw InfeasibleMove(what, binding, tmin);
  }
  return plan;
}

MinimumDuration minimum_duration(Kind kind, double theta, const Limits& limits, TimingMode mode) {
  MinimumDuration out;
  const double th = std::abs(theta);
  if (th == 0.0 || !std::isfinite(th)) return out;
  out.duration_s = shortest(kind, th, limits, mode);
  if (out.duration_s == 0.0) return out;
  if (std::isinf(out.duration_s) && steps_acceleration(kind) && limits.has_jerk()) {
    out.binding_limit = "jerk";
    return out;
  }
  out.binding_limit = binding_at_minimum(kind, th, limits, mode, out.duration_s);
  return out;
}

namespace {

// Brent over log T on [T_lo, T_hi] of the summed energy of `plan_at(T)`.
template <typename EnergyAt>
double minimise_over_duration(EnergyAt&& energy_at, double t_lo, double t_hi, double tol = 1e-10) {
  const auto r =
      minimize_bracketed([&](double u) { return energy_at(std::exp(u)); }, std::log(t_lo), std::log(t_hi), tol);
  return std::exp(r.x);
}

double fixed_power_w(const Motor& m) {
  const double K = m.torque_constant_nm_a;
  return m.standby_power_w + m.resistance_ohm * m.constant_torque_nm * m.constant_torque_nm / (K * K);
}

}  // namespace

namespace {
MultiAxisPlan plan_axes_impl(std::span<const AxisMove> axes, double T, TimingMode mode, bool refine) {
  MultiAxisPlan out;
  out.duration_s = T;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const AxisMove& a = axes[i];
    try {
      out.plans.push_back(plan_move_impl(a.kind, a.theta_rad, T, a.limits, a.motor, mode, refine));
      out.energies.push_back(energy(out.plans.back().profile, a.motor));
    } catch (const InfeasibleMove& e) {
      if (axes.size() == 1) throw;
      double longest = 0.0;
      for (const AxisMove& b : axes)
        longest = std::max(longest, minimum_duration(b.kind, b.theta_rad, b.limits, mode).duration_s);
      throw InfeasibleMove("axis " + std::to_string(i) + ": " + e.what() +
                               "; the shortest feasible shared duration is " + fmt(longest) + " s",
                           e.binding_limit(), longest);
    }
  }
  return out;
}
}  // namespace

MultiAxisPlan plan_axes(std::span<const AxisMove> axes, double T, TimingMode mode) {
  return plan_axes_impl(axes, T, mode, true);
}

MultiAxisPlan optimize_axes_duration(std::span<const AxisMove> axes, std::optional<double> deadline, TimingMode mode) {
  if (axes.empty()) throw std::invalid_argument("a move needs at least one axis");
  double t_min = 0.0, fixed = 0.0, dynamic = 0.0;
  for (const AxisMove& a : axes) {
    if (std::string e = a.motor.validate(); !e.empty()) throw std::invalid_argument(e);
    if (std::string e = validate_move(a.theta_rad, 1.0); !e.empty()) throw std::invalid_argument(e);
    t_min = std::max(t_min, minimum_duration(a.kind, a.theta_rad, a.limits, mode).duration_s);
    fixed += fixed_power_w(a.motor);
    const double K = a.motor.torque_constant_nm_a, n = a.motor.gear_ratio;
    dynamic += 12.0 * a.motor.resistance_ohm * std::pow(a.motor.inertia_kg_m2 * n * a.theta_rad / K, 2.0);
  }
  if (std::isinf(t_min)) plan_axes(axes, 1.0, mode);  // throws the axis' reason
  if (deadline) {
    if (!(*deadline > 0.0) || !std::isfinite(*deadline)) {
      throw std::invalid_argument("deadline = " + fmt(*deadline) + " s is outside 0 < deadline < infinity");
    }
    if (*deadline < t_min) {
      throw InfeasibleMove(
          "the deadline " + fmt(*deadline) + " s is shorter than the shortest feasible duration " + fmt(t_min) + " s",
          minimum_duration(axes[0].kind, axes[0].theta_rad, axes[0].limits, mode).binding_limit, t_min);
    }
  }
  if (!(fixed > 0.0)) {
    if (!deadline) {
      throw std::invalid_argument(
          "no fixed losses (standby_power and constant_torque are 0): the energy keeps falling as the move "
          "lengthens, so there is no optimal duration; give standby_power, constant_torque or a deadline");
    }
    MultiAxisPlan p = plan_axes(axes, *deadline, mode);
    p.deadline_bound = true;
    return p;
  }
  const double lo = std::max(t_min * (1.0 + 1e-9), 1e-9);
  // The inertia model's T* = (3 M c θ² / P_f)^(1/4) with M = 12 puts the optimum well inside.
  const double estimate = std::pow(3.0 * dynamic / fixed, 0.25);
  double hi = std::max({10.0 * estimate, 10.0 * lo, 1e-3});
  if (deadline) hi = std::min(hi, *deadline);
  auto total = [&](double T) {
    try {
      double sum = 0.0;
      const MultiAxisPlan p = plan_axes_impl(axes, T, mode, false);
      for (std::size_t i = 0; i < axes.size(); ++i) sum += objective_j(p.energies[i], axes[i].motor);
      return sum;
    } catch (const InfeasibleMove&) {
      return std::numeric_limits<double>::max();
    }
  };
  // A battery plan costs its timings from their profiles: T to 1e-6 of itself (well inside a SYNC
  // period) keeps the search to a few dozen plans.
  const bool costly = std::any_of(axes.begin(), axes.end(), [](const AxisMove& a) {
    return a.motor.objective == Objective::kBattery &&
           (a.motor.regen_efficiency < 1.0 || a.motor.motoring_efficiency < 1.0);
  });
  const double T = hi > lo ? minimise_over_duration(total, lo, hi, costly ? 1e-6 : 1e-10) : hi;
  MultiAxisPlan p = plan_axes(axes, T, mode);
  p.deadline_bound = deadline && T >= *deadline * (1.0 - 1e-9);
  return p;
}

DurationPlan optimize_duration(Kind kind, double theta, const Limits& limits, const Motor& motor,
                               std::optional<double> deadline, TimingMode mode) {
  const AxisMove axis{kind, theta, limits, motor};
  MultiAxisPlan p = optimize_axes_duration(std::span(&axis, 1), deadline, mode);
  return {std::move(p.plans.front()), p.energies.front(), p.deadline_bound};
}

}  // namespace joule::profiles
