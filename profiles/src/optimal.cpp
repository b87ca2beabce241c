#include "joule/profiles/optimal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "joule/profiles/shape.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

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

// The arc structure in closed form. The acceleration phase is a triangle (rise r at +J, fall at
// −c) or, where the triangle would pass A, a plateau (rise ρ = A/J, hold, fall f = A/c); its
// position and velocity at t0 are polynomials in r or f, so each of the four cases (t0 = 1/2, or
// a cruise at V from t0; triangle or plateau) is one quadratic. A case holds when its root keeps
// c <= J and the plateau's hold non-negative; else the next case is tried, and when none holds the
// move is shorter than the time optimum.
OptimalShape general(double vn, double an, double jn) noexcept {
  OptimalShape none;
  const bool j_inf = std::isinf(jn), a_inf = std::isinf(an);
  if (j_inf && a_inf) {
    if (vn >= 1.5) return assemble(kInf, kInf, 12.0, 0.5);
    const double t0 = 1.5 * (1.0 - 1.0 / vn);
    if (!(t0 > 0.0)) return none;
    return assemble(kInf, kInf, 2.0 * vn / (t0 * t0), t0);
  }
  const double rho = j_inf ? 0.0 : an / jn;
  // t0 = 1/2: p(t0) = 1/2.
  {
    constexpr double t0 = 0.5;
    double c = kNaN, v_end = kNaN;
    if (j_inf && an >= 6.0) {
      c = 12.0;  // the parabola: a singular arc from t = 0
      v_end = 1.5;
    } else if (!j_inf && jn >= 24.0) {
      const double r = 12.0 / jn / (1.0 + std::sqrt(1.0 - 24.0 / jn));  // r(1 − r) = 6/J
      if (r <= t0 / 2.0 && jn * r <= an) {
        c = jn * r / (t0 - r);
        v_end = jn * r * t0 / 2.0;
      }
    }
    if (std::isnan(c) && !a_inf && rho <= t0) {
      const double C = an * (t0 * rho / 2.0 - rho * rho / 3.0) + an * (t0 - rho) * (t0 - rho) / 2.0;
      if (C >= 0.5) {
        const double f = std::sqrt(6.0 * (C - 0.5) / an);
        if (f >= rho && f <= t0 - rho) {
          c = f > 0.0 ? an / f : kInf;
          v_end = an * (t0 - rho / 2.0 - f / 2.0);
        }
      }
    }
    if (std::isnan(c)) return none;
    if (v_end <= vn) return assemble(jn, an, c, t0);
  }
  // Cruise at vn from t0 to 1 − t0: v(t0) = vn and 2p(t0) + vn(1 − 2t0) = 1.
  if (!(vn > 1.0)) return none;
  if (j_inf) {
    const double t0 = 1.5 * (1.0 - 1.0 / vn);  // a singular arc from t = 0 reaches vn at t0
    if (2.0 * vn / t0 <= an) return assemble(jn, an, 2.0 * vn / (t0 * t0), t0);
  } else {
    // r + t0 = 3(1 − 1/vn)/2 and r·t0 = 2vn/J.
    const double K = 1.5 * (1.0 - 1.0 / vn), P = 2.0 * vn / jn;
    const double disc = K * K - 4.0 * P;
    if (disc >= 0.0) {
      const double t0 = (K + std::sqrt(disc)) / 2.0, r = P / t0;
      if (jn * r <= an) {
        if (r <= t0 / 2.0 && t0 <= 0.5) return assemble(jn, an, jn * r / (t0 - r), t0);
        return none;
      }
    }
  }
  if (a_inf) return none;
  // Plateau: t0² − (ρ + w)t0 + w(2ρ + w) − 3(vn − 1)/A = 0 with w = 2vn/A, f = 2t0 − ρ − w.
  const double w = 2.0 * vn / an, m = (rho + w) / 2.0;
  const double disc = m * m - (w * (2.0 * rho + w) - 3.0 * (vn - 1.0) / an);
  if (!(disc >= 0.0)) return none;
  const double t0 = m + std::sqrt(disc), f = 2.0 * t0 - rho - w;
  if (!(f >= rho && t0 <= w && t0 <= 0.5)) return none;
  return assemble(jn, an, f > 0.0 ? an / f : kInf, t0);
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

namespace {

// The classic time optimum: an acceleration phase of `phase_s` (jerk-limited rise, hold at A,
// mirrored fall) to the peak velocity, a cruise at V when it binds, and the mirrored deceleration.
struct TimeOptimum {
  double duration_s = 0.0;
  double phase_s = 0.0;
};

TimeOptimum time_optimum(double theta_rad, const Limits& limits) noexcept {
  const double th = std::abs(theta_rad);
  const double V = limits.velocity, A = limits.acceleration, J = limits.jerk;
  if (th == 0.0) return {};
  if (!limits.has_jerk()) {
    if (!limits.has_acceleration()) return {limits.has_velocity() ? th / V : 0.0, 0.0};
    if (!limits.has_velocity() || th <= V * V / A) return {2.0 * std::sqrt(th / A), std::sqrt(th / A)};
    return {th / V + V / A, V / A};
  }
  // Duration of a jerk-limited acceleration phase from rest to v.
  auto phase = [&](double v) {
    if (!limits.has_acceleration() || v <= A * A / J) return 2.0 * std::sqrt(v / J);
    return v / A + A / J;
  };
  if (limits.has_velocity() && V * phase(V) <= th) return {th / V + phase(V), phase(V)};
  // No cruise: the peak velocity v solves v·phase(v) = θ.
  double v = std::cbrt(th * std::sqrt(J) / 2.0);
  v *= v;
  if (limits.has_acceleration() && v > A * A / J) {
    const double b = A / J;
    v = A / 2.0 * (-b + std::sqrt(b * b + 4.0 * th / A));
  }
  return {2.0 * phase(v), phase(v)};
}

}  // namespace

double time_optimal_duration(double theta_rad, const Limits& limits) noexcept {
  return time_optimum(theta_rad, limits).duration_s;
}

OptimalShape time_optimal_shape(double theta_rad, const Limits& limits) noexcept {
  const TimeOptimum t = time_optimum(theta_rad, limits);
  if (!(t.duration_s > 0.0) || !(t.phase_s > 0.0)) return {};
  const double th = std::abs(theta_rad), T = t.duration_s;
  const double an = limits.acceleration * T * T / th, jn = limits.jerk * T * T * T / th;
  // α = min(J·t, A, J·(t0 − t)): the singular arc at the jerk limit is the bang of the time optimum.
  return assemble(jn, an, std::isinf(jn) ? kInf : jn, std::min(0.5, t.phase_s / T));
}

}  // namespace joule::profiles
