#include "joule/profiles/plan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "joule/profiles/optimal.hpp"
#include "joule/profiles/scalar_search.hpp"
#include "joule/profiles/shape.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kTiny = 1e-9;
constexpr double kMinR2 = 1.0 / 64.0;
constexpr double kMaxR2 = 64.0;

// Limits in normalised units (θ = T = 1).
struct NormLimits {
  double v = kInf, a = kInf, j = kInf;
};

NormLimits normalise(const Limits& l, double theta, double T) {
  const double th = std::abs(theta);
  return {l.velocity * T / th, l.acceleration * T * T / th, l.jerk * T * T * T / th};
}

// Weights of ∫α² and ∫ω² in the normalised objective: the motor's J²/T³ and b²/T.
struct Weights {
  double acc = 1.0, vel = 0.0;
};

Weights weights_for(const std::optional<Motor>& motor, double T) {
  if (!motor) return {};
  const double J = motor->inertia_kg_m2, b = motor->viscous_nm_s_rad;
  Weights w{J * J / (T * T * T), b * b / T};
  if (w.acc == 0.0 && w.vel == 0.0) return {};
  return w;
}

ShapeMetrics metrics(Kind kind, const Timing& t) {
  std::array<Piece, kMaxSegments> pieces{};
  const std::size_t n = paper_shape(kind, t, pieces);
  return measure_shape(std::span(pieces.data(), n));
}

double ratio(double value, double limit) { return std::isinf(limit) ? 0.0 : value / limit; }

// Peaks computed from the shape land a few ulps off a limit they were solved to meet.
constexpr double kLimitSlack = 1e-11;

// log of the largest constraint ratio: <= 0 feasible. Continuous, so brackets can be found.
double violation(Kind kind, const Timing& t, const NormLimits& lim) {
  const ShapeMetrics m = metrics(kind, t);
  double r = std::max({ratio(m.peak_velocity, lim.v), ratio(m.peak_acceleration, lim.a)});
  if (std::isfinite(lim.j)) r = std::max(r, m.peak_jerk / lim.j);
  if (kind == Kind::kSCurve || kind == Kind::kAsCurve) {
    r = std::max({r, t.x1 / t.x2, (t.x1 + t.x2) * (1.0 + t.r2)});
  }
  return std::log(std::max(r, 1e-300)) - kLimitSlack;
}

double objective(Kind kind, const Timing& t, const Weights& w) {
  if (w.vel == 0.0) return w.acc * closed_form_m(kind, t);
  const ShapeMetrics m = metrics(kind, t);
  return w.acc * m.m + w.vel * m.w;
}

// The S/AS-curve's jerk time x1 for given x2 and r2: the paper's floor without a jerk limit, else
// the shortest the limit allows (where none does, the x1 of least jerk, so that the violation
// stays continuous).
double jerk_time(double x2, double r2, double jn) {
  if (std::isinf(jn)) return kJerkTimeFloor;
  const double g = std::max(1.0, 1.0 / (r2 * r2));
  const double B = 2.0 - x2 * (1.0 + r2);
  const double Q = 2.0 * g / (jn * x2);
  const double disc = B * B - 4.0 * (1.0 + r2) * Q;
  if (disc < 0.0 || B <= 0.0) return std::max(B, kTiny) / (2.0 * (1.0 + r2));
  return 2.0 * Q / (B + std::sqrt(disc));
}

struct Interval {
  double lo = 0.0, hi = 0.0;
};

// Where h <= 0 on [a, b]. The violation can have several valleys (structural and limit ratios
// take turns), so the deepest is bracketed by a coarse pass before Brent refines it; the interval
// returned is the feasible component around it.
template <typename H>
std::optional<Interval> feasible_interval(H&& h, double a, double b, double tol) {
  constexpr int kProbes = 48;
  int best_i = 0;
  double best_h = std::numeric_limits<double>::max();
  std::array<double, kProbes + 1> xs{};
  for (int i = 0; i <= kProbes; ++i) {
    xs[static_cast<std::size_t>(i)] = a + (b - a) * i / kProbes;
    const double v = h(xs[static_cast<std::size_t>(i)]);
    if (v < best_h) best_h = v, best_i = i;
  }
  const double lo = xs[static_cast<std::size_t>(std::max(best_i - 1, 0))];
  const double hi = xs[static_cast<std::size_t>(std::min(best_i + 1, kProbes))];
  auto best = minimize_bracketed(h, lo, hi, tol);
  if (best_h < best.value) best = {xs[static_cast<std::size_t>(best_i)], best_h, 0};
  if (!(best.value <= 0.0)) return std::nullopt;
  Interval iv{a, b};
  if (h(a) > 0.0) iv.lo = find_root(h, a, best.x, tol).x;
  if (h(b) > 0.0) iv.hi = find_root(h, best.x, b, tol).x;
  if (std::isnan(iv.lo)) iv.lo = best.x;
  if (std::isnan(iv.hi)) iv.hi = best.x;
  return iv;
}

struct Search {
  bool feasible = false;
  Timing timing{};
};

// One free parameter with an unconstrained closed-form optimum `x_star` (NaN: none).
template <typename MakeTiming>
Search search_1d(Kind kind, MakeTiming make, double a, double b, double x_star, const NormLimits& lim,
                 const Weights& w, double tol) {
  auto h = [&](double x) { return violation(kind, make(x), lim); };
  const bool closed = w.vel == 0.0 && !std::isnan(x_star);
  if (closed && h(x_star) <= 0.0) return {true, make(x_star)};
  const auto iv = feasible_interval(h, a, b, tol);
  if (!iv) return {};
  if (closed) return {true, make(std::clamp(x_star, iv->lo, iv->hi))};
  const auto best = minimize_bracketed([&](double x) { return objective(kind, make(x), w); }, iv->lo, iv->hi, tol);
  return {true, make(best.x)};
}

// S-curve x2 minimising the closed form with x1 fixed: 9x2² − (3s + 4x1)x2 + 2x1s = 0, s = 1 − x1.
double s_curve_x2_star(double x1) {
  const double s = 1.0 - x1, b = 3.0 * s + 4.0 * x1;
  return (b + std::sqrt(b * b - 72.0 * x1 * s)) / 18.0;
}

Search search(Kind kind, const NormLimits& lim, const Weights& w) {
  constexpr double tol = 1e-11;
  switch (kind) {
    case Kind::kParabolic:
      return {violation(kind, {}, lim) <= 0.0, {}};
    case Kind::kTrapezoid:
      return search_1d(kind, [](double x) { return Timing{x, 0.0, 1.0}; }, kTiny, 0.5, 1.0 / 3.0, lim, w, tol);
    case Kind::kQuadraticSpline:
      return search_1d(kind, [](double x) { return Timing{x, 0.0, 1.0}; }, kTiny, 0.25, 1.0 / 6.0, lim, w, tol);
    case Kind::kSCurve: {
      auto make = [&](double x2) { return Timing{jerk_time(x2, 1.0, lim.j), x2, 1.0}; };
      const double star = std::isinf(lim.j) ? s_curve_x2_star(kJerkTimeFloor) : std::nan("");
      return search_1d(kind, make, kTiny, 0.5, star, lim, w, tol);
    }
    case Kind::kAsCurve: {
      if (w.vel == 0.0 && std::isinf(lim.j)) {
        // With x1 at the floor, ∂M/∂R2 = 0 gives 2s·R2² + 3s·R2 + s − 2 = 0 (s = x1 + x2): R2 in
        // closed form for each x2, leaving one bracketed search. Used when no limit binds.
        const double x1 = kJerkTimeFloor;
        auto make = [x1](double x2) {
          const double sum = x1 + x2;
          return Timing{x1, x2, (-3.0 * sum + std::sqrt(sum * sum + 16.0 * sum)) / (4.0 * sum)};
        };
        const auto best = minimize_bracketed(
            [&](double x2) {
              const Timing t = make(x2);
              return (t.x1 + t.x2) * (1.0 + t.r2) < 1.0 ? closed_form_m(kind, t) : std::numeric_limits<double>::max();
            },
            x1, 0.5, tol);
        if (violation(kind, make(best.x), lim) <= 0.0) return {true, make(best.x)};
      }
      auto make_for = [&](double r2) {
        return [&lim, r2](double x2) { return Timing{jerk_time(x2, r2, lim.j), x2, r2}; };
      };
      auto inner_violation = [&](double u) {
        const double r2 = std::exp(u);
        auto make = make_for(r2);
        return minimize_bracketed([&](double x2) { return violation(kind, make(x2), lim); }, kTiny,
                                  1.0 / (1.0 + r2), tol).value;
      };
      auto inner_best = [&](double u) -> Search {
        const double r2 = std::exp(u);
        return search_1d(kind, make_for(r2), kTiny, 1.0 / (1.0 + r2), std::nan(""), lim, w, tol);
      };
      const auto iv = feasible_interval(inner_violation, std::log(kMinR2), std::log(kMaxR2), 1e-10);
      if (!iv) return {};
      const auto best = minimize_bracketed(
          [&](double u) {
            const Search s = inner_best(u);
            return s.feasible ? objective(kind, s.timing, w) : std::numeric_limits<double>::max();
          },
          iv->lo, iv->hi, 1e-10);
      return inner_best(best.x);
    }
    case Kind::kOptimal:
      break;
  }
  return {};
}

std::string fmt(double v) { return format_number(v); }

std::string join_binding(const ShapeMetrics& m, const NormLimits& lim, double tolerance) {
  std::vector<const char*> names;
  auto add = [&](const char* name, double value, double limit) {
    if (std::isfinite(limit) && value >= limit * (1.0 - tolerance)) names.push_back(name);
  };
  add("velocity", m.peak_velocity, lim.v);
  add("acceleration", m.peak_acceleration, lim.a);
  add("jerk", m.peak_jerk, lim.j);
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    out += (i == 0 ? "" : i + 1 == names.size() ? " and " : ", ") + std::string(names[i]);
  }
  return out;
}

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

bool steps_acceleration(Kind kind) { return kind == Kind::kParabolic || kind == Kind::kTrapezoid; }

// Whether any timing of the kind can do |θ| in T under the limits.
bool feasible(Kind kind, double theta, double T, const Limits& limits, TimingMode mode) {
  const NormLimits lim = normalise(limits, theta, T);
  if (kind == Kind::kOptimal) return solve_optimal_shape(lim.v, lim.a, lim.j).feasible;
  if (mode == TimingMode::kPaper || kind == Kind::kParabolic) {
    return violation(kind, kind == Kind::kParabolic ? Timing{} : paper_timing(kind), lim) <= 0.0;
  }
  return search(kind, lim, Weights{}).feasible;
}

Profile build(Kind kind, const Timing& t, double theta, double T) {
  std::array<Piece, kMaxSegments> pieces{};
  const std::size_t n = paper_shape(kind, t, pieces);
  return Profile::from_shape(kind, t, std::span(pieces.data(), n), theta, T);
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
    what += " exceeds the " + min.binding_limit + (min.binding_limit.find(" and ") == std::string::npos ? " limit" : " limits") +
            "; the shortest feasible duration is " + fmt(min.duration_s) + " s";
  }
  throw InfeasibleMove(what, min.binding_limit, min.duration_s);
}

}  // namespace

InfeasibleMove::InfeasibleMove(const std::string& what, std::string binding_limit, double minimum_duration_s)
    : std::invalid_argument(what), binding_(std::move(binding_limit)), minimum_duration_(minimum_duration_s) {}

Plan plan_move(Kind kind, double theta, double T, const Limits& limits, const std::optional<Motor>& motor,
               TimingMode mode) {
  check_inputs(theta, T, limits, motor);
  Plan plan;
  if (theta == 0.0) {
    // Nothing moves; keep the unconstrained optimal timing so the shape is still described.
    const Timing t = kind == Kind::kOptimal || kind == Kind::kParabolic ? Timing{}
                     : mode == TimingMode::kPaper                      ? paper_timing(kind)
                                                                       : search(kind, {}, Weights{}).timing;
    if (kind == Kind::kOptimal) {
      const OptimalShape s = solve_optimal_shape(kInf, kInf, kInf);
      plan.profile = Profile::from_shape(kind, s.timing, std::span(s.pieces.data(), s.count), 0.0, T);
    } else {
      plan.profile = build(kind, t, 0.0, T);
    }
    plan.note = "zero move: nothing moves";
    return plan;
  }
  const NormLimits lim = normalise(limits, theta, T);
  if (kind == Kind::kOptimal) {
    const OptimalShape s = solve_optimal_shape(lim.v, lim.a, lim.j);
    if (!s.feasible) throw_infeasible(kind, theta, T, limits, mode);
    plan.profile = Profile::from_shape(kind, s.timing, std::span(s.pieces.data(), s.count), theta, T);
    if (motor && motor->viscous_nm_s_rad > 0.0) {
      plan.note = "optimal minimises the inertial copper loss (integral of acceleration squared); viscous friction is not in its shape";
    }
  } else {
    Timing t{};
    if (mode == TimingMode::kPaper && kind != Kind::kParabolic) {
      t = paper_timing(kind);
      if (violation(kind, t, lim) > 0.0) throw_infeasible(kind, theta, T, limits, mode);
      plan.note = "the paper's published timing";
    } else {
      const Search s = search(kind, lim, weights_for(motor, T));
      if (!s.feasible) throw_infeasible(kind, theta, T, limits, mode);
      t = s.timing;
      if (kind == Kind::kSCurve || kind == Kind::kAsCurve) {
        plan.note = limits.has_jerk()
                        ? "x1 is the shortest jerk time the jerk limit allows"
                        : "x1 held at the paper's floor 0.01: without a jerk limit the energy falls toward the trapezoid's as x1 -> 0";
      }
    }
    plan.profile = build(kind, t, theta, T);
  }
  const ShapeMetrics m{plan.profile.m(), 0.0, plan.profile.peak_velocity() * T / std::abs(theta),
                       plan.profile.peak_acceleration() * T * T / std::abs(theta),
                       plan.profile.peak_jerk() * T * T * T / std::abs(theta), 1.0, 0.0};
  if (std::string binding = join_binding(m, lim, 1e-7); !binding.empty()) {
    const bool several = binding.find(" and ") != std::string::npos;
    plan.note += (plan.note.empty() ? "" : "; ") + std::string("the ") + binding + (several ? " limits bind" : " limit binds");
  }
  return plan;
}

Plan plan_move(Kind kind, const Timing& timing, double theta, double T, const Limits& limits) {
  check_inputs(theta, T, limits, std::nullopt);
  if (std::string e = validate(kind, timing); !e.empty()) throw std::invalid_argument(e);
  Plan plan;
  if (kind == Kind::kOptimal) return plan_move(kind, theta, T, limits);
  plan.profile = make_profile(kind, timing, theta, T);
  if (theta != 0.0 && violation(kind, timing, normalise(limits, theta, T)) > 0.0) {
    // Explicit timing: the shortest duration is that of this timing.
    const ShapeMetrics m = metrics(kind, timing);
    const double th = std::abs(theta);
    const double tv = limits.has_velocity() ? m.peak_velocity * th / limits.velocity : 0.0;
    const double ta = limits.has_acceleration() ? std::sqrt(m.peak_acceleration * th / limits.acceleration) : 0.0;
    const double tj = limits.has_jerk() ? std::cbrt(m.peak_jerk * th / limits.jerk) : 0.0;
    const double tmin = std::max({tv, ta, tj});
    const char* binding = tmin == tv ? "velocity" : tmin == ta ? "acceleration" : "jerk";
    std::string what = std::string(to_string(kind)) + " with this timing: a move of " + fmt(theta) + " rad in " + fmt(T) +
                       " s exceeds the " + binding + " limit";
    what += std::isinf(tmin) ? " at any duration" : "; the shortest feasible duration is " + fmt(tmin) + " s";
    throw InfeasibleMove(what, binding, tmin);
  }
  return plan;
}

MinimumDuration minimum_duration(Kind kind, double theta, const Limits& limits, TimingMode mode) {
  MinimumDuration out;
  if (theta == 0.0) return out;
  const double th = std::abs(theta);
  if (steps_acceleration(kind) && limits.has_jerk()) return {kInf, "jerk"};
  double lo = time_optimal_duration(th, limits);
  if (kind == Kind::kOptimal) {
    out.duration_s = lo;
  } else {
    double hi = std::max(lo, 1e-6);
    int doublings = 0;
    while (!feasible(kind, th, hi, limits, mode)) {
      lo = hi;
      hi *= 2.0;
      if (++doublings > 200) return {kInf, "jerk"};
    }
    for (int i = 0; i < 200 && hi - lo > 1e-12 * hi; ++i) {
      const double mid = lo == 0.0 ? hi / 2.0 : std::sqrt(lo * hi);
      (feasible(kind, th, mid, limits, mode) ? hi : lo) = mid;
    }
    out.duration_s = hi;
  }
  if (out.duration_s == 0.0) return out;
  // The limits that bind: those the plan just above the minimum reaches.
  const double T = out.duration_s * (1.0 + 1e-6);
  try {
    const Plan p = plan_move(kind, th, T, limits, std::nullopt, mode);
    const NormLimits lim = normalise(limits, th, T);
    const ShapeMetrics m{p.profile.m(), 0.0, p.profile.peak_velocity() * T / th, p.profile.peak_acceleration() * T * T / th,
                         p.profile.peak_jerk() * T * T * T / th, 1.0, 0.0};
    out.binding_limit = join_binding(m, lim, 1e-3);
  } catch (const InfeasibleMove&) {
  }
  if (out.binding_limit.empty()) {
    out.binding_limit = limits.has_jerk() ? "jerk" : limits.has_acceleration() ? "acceleration" : "velocity";
  }
  return out;
}

namespace {

// Brent over log T on [T_lo, T_hi] of the summed energy of `plan_at(T)`.
template <typename EnergyAt>
double minimise_over_duration(EnergyAt&& energy_at, double t_lo, double t_hi) {
  const auto r = minimize_bracketed([&](double u) { return energy_at(std::exp(u)); }, std::log(t_lo), std::log(t_hi), 1e-10);
  return std::exp(r.x);
}

double fixed_power_w(const Motor& m) {
  const double K = m.torque_constant_nm_a;
  return m.standby_power_w + m.resistance_ohm * m.constant_torque_nm * m.constant_torque_nm / (K * K);
}

}  // namespace

MultiAxisPlan plan_axes(std::span<const AxisMove> axes, double T, TimingMode mode) {
  MultiAxisPlan out;
  out.duration_s = T;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const AxisMove& a = axes[i];
    try {
      out.plans.push_back(plan_move(a.kind, a.theta_rad, T, a.limits, a.motor, mode));
      out.energies.push_back(energy(out.plans.back().profile, a.motor));
    } catch (const InfeasibleMove& e) {
      if (axes.size() == 1) throw;
      double longest = 0.0;
      for (const AxisMove& b : axes) longest = std::max(longest, minimum_duration(b.kind, b.theta_rad, b.limits, mode).duration_s);
      throw InfeasibleMove("axis " + std::to_string(i) + ": " + e.what() + "; the shortest feasible shared duration is " +
                               fmt(longest) + " s",
                           e.binding_limit(), longest);
    }
  }
  return out;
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
      throw InfeasibleMove("the deadline " + fmt(*deadline) + " s is shorter than the shortest feasible duration " +
                               fmt(t_min) + " s",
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
      for (const Energy& e : plan_axes(axes, T, mode).energies) sum += e.total_j();
      return sum;
    } catch (const InfeasibleMove&) {
      return std::numeric_limits<double>::max();
    }
  };
  const double T = hi > lo ? minimise_over_duration(total, lo, hi) : hi;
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
