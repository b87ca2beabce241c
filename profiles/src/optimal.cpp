#include "joule/profiles/optimal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "joule/profiles/scalar_search.hpp"
#include "joule/profiles/shape.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Stands in for an unlimited singular-arc slope when the jerk is unlimited (normalised units).
constexpr double kSteepest = 1e12;

struct AccelPhase {
  std::array<Piece, 3> pieces{};
  double v_end = 0.0;
  double p_end = 0.0;
};

// α(t) = min(jn·t, an, c·(t0 − t)) on [0, t0].
AccelPhase accel_phase(double jn, double an, double c, double t0) noexcept {
  AccelPhase ph;
  double rise = 0.0, peak = 0.0;
  if (std::isinf(jn)) {
    peak = std::min(an, c * t0);
  } else {
    rise = c * t0 / (jn + c);
    peak = jn * rise;
    if (peak > an) {
      peak = an;
      rise = an / jn;
    }
  }
  const double fall = std::min(t0 - rise, peak / c);
  const double hold = std::max(0.0, t0 - rise - fall);
  ph.pieces = {Piece{rise, 0.0, std::isinf(jn) ? 0.0 : jn}, Piece{hold, peak, 0.0}, Piece{fall, peak, -c}};
  double v = 0.0, p = 0.0;
  for (const Piece& q : ph.pieces) {
    const double d = q.duration;
    p += v * d + q.acceleration * d * d / 2.0 + q.jerk * d * d * d / 6.0;
    v += q.acceleration * d + q.jerk * d * d / 2.0;
  }
  ph.v_end = v;
  ph.p_end = p;
  return ph;
}

OptimalShape assemble(double jn, double an, double c, double t0) noexcept {
  OptimalShape s;
  const AccelPhase ph = accel_phase(jn, an, c, t0);
  std::size_t n = 0;
  for (const Piece& q : ph.pieces) {
    if (q.duration > 0.0) s.pieces[n++] = q;
  }
  const std::size_t accel_count = n;
  const double cruise = 1.0 - 2.0 * t0;
  if (cruise > 0.0) s.pieces[n++] = {cruise, 0.0, 0.0};
  n = append_mirror(std::span(s.pieces.data(), accel_count), s.pieces, n);
  s.count = n;
  s.feasible = true;
  s.c = c;
  s.timing = {ph.pieces[0].duration, t0, 1.0};
  return s;
}

// Searches c in log space over (0, c_max] for g(c) = 0, g increasing in c; saturates at the ends
// (at a bracket's end g is zero only to rounding).
template <typename G>
double solve_slope(G&& g, double c_max) noexcept {
  constexpr double kFlattest = 1e-9;
  if (g(c_max) <= 0.0) return c_max;
  if (g(kFlattest) >= 0.0) return kFlattest;
  const auto r = find_root([&](double u) { return g(std::exp(u)); }, std::log(kFlattest), std::log(c_max), 1e-15);
  return std::exp(r.x);
}

OptimalShape general(double vn, double an, double jn) noexcept {
  OptimalShape none;
  const double c_max = std::isinf(jn) ? kSteepest : jn;
  // A: the velocity limit does not bind; the singular arc passes through zero at T/2.
  auto distance_a = [&](double c) { return 2.0 * accel_phase(jn, an, c, 0.5).p_end - 1.0; };
  if (distance_a(c_max) < -1e-12) return none;  // even the steepest profile is too short
  const double c = std::isinf(jn) && std::isinf(an) ? 12.0 : solve_slope(distance_a, c_max);
  if (accel_phase(jn, an, c, 0.5).v_end <= vn * (1.0 + 1e-12)) return assemble(jn, an, c, 0.5);

  // B: cruise at vn from t0 to 1 − t0; for each t0 the slope that reaches vn at t0.
  auto slope_for = [&](double t0) {
    if (std::isinf(jn) && std::isinf(an)) return 2.0 * vn / (t0 * t0);
    return solve_slope([&](double cc) { return accel_phase(jn, an, cc, t0).v_end - vn; }, c_max);
  };
  auto reachable = [&](double t0) { return accel_phase(jn, an, c_max, t0).v_end - vn; };
  double t_lo = 0.0;
  if (!(std::isinf(jn) && std::isinf(an))) {
    const auto r = find_root(reachable, 1e-12, 0.5, 1e-15);
    if (std::isnan(r.x)) return none;
    t_lo = r.x;
  }
  auto distance_b = [&](double t0) {
    const double cc = slope_for(t0);
    return 2.0 * accel_phase(jn, an, cc, t0).p_end + vn * (1.0 - 2.0 * t0) - 1.0;
  };
  const double lo = std::max(t_lo, 1e-12);
  if (distance_b(lo) < -1e-12) return none;
  const auto r = find_root(distance_b, lo, 0.5, 1e-15);
  if (std::isnan(r.x)) return distance_b(lo) <= 1e-12 ? assemble(jn, an, slope_for(lo), lo) : none;
  return assemble(jn, an, slope_for(r.x), r.x);
}

}  // namespace

OptimalShape solve_optimal_shape(double vn, double an, double jn, bool closed_forms) noexcept {
  if (!(vn > 0.0) || !(an > 0.0) || !(jn > 0.0)) return {};
  if (closed_forms) {
    const bool v = std::isfinite(vn), a = std::isfinite(an), j = std::isfinite(jn);
    // Where a limit does not bind at all, drop it; then one limit alone has a closed form.
    if (!a && !j && vn >= 1.5) return assemble(kInf, kInf, 12.0, 0.5);
    if (!v && !j && an >= 6.0) return assemble(kInf, kInf, 12.0, 0.5);
    if (!v && !a) {
      if (jn < 32.0) return {};
      const double tau = (1.0 - std::sqrt(1.0 - 24.0 / jn)) / 2.0;
      return assemble(jn, kInf, jn * tau / (0.5 - tau), 0.5);
    }
    if (!v && !j) {
      if (an < 4.0) return {};
      const double t1 = (1.0 - std::sqrt(3.0 - 12.0 / an)) / 2.0;
      return assemble(kInf, an, 2.0 * an / (1.0 - 2.0 * t1), 0.5);
    }
    if (!a && !j) {
      if (vn <= 1.0) return {};
      const double ta = 1.5 * (1.0 - 1.0 / vn);
      return assemble(kInf, kInf, 2.0 * vn / (ta * ta), ta);
    }
  }
  return general(vn, an, jn);
}

double time_optimal_duration(double theta_rad, const Limits& limits) noexcept {
  const double th = std::abs(theta_rad);
  const double V = limits.velocity, A = limits.acceleration, J = limits.jerk;
  if (th == 0.0) return 0.0;
  if (!limits.has_jerk()) {
    if (!limits.has_acceleration()) return limits.has_velocity() ? th / V : 0.0;
    if (!limits.has_velocity() || th <= V * V / A) return 2.0 * std::sqrt(th / A);
    return th / V + V / A;
  }
  // Duration of a jerk-limited acceleration phase from rest to v.
  auto phase = [&](double v) {
    if (!limits.has_acceleration() || v <= A * A / J) return 2.0 * std::sqrt(v / J);
    return v / A + A / J;
  };
  if (limits.has_velocity() && V * phase(V) <= th) return th / V + phase(V);
  // No cruise: the peak velocity v solves v·phase(v) = θ.
  double v = std::cbrt(th * std::sqrt(J) / 2.0);
  v *= v;
  if (limits.has_acceleration() && v > A * A / J) {
    v = A / 2.0 * (-A / J + std::sqrt(A * A / (J * J) + 4.0 * th / A));
  }
  return 2.0 * phase(v);
}

}  // namespace joule::profiles
