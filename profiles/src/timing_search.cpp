// SPDX-License-Identifier: Apache-2.0
#include "timing_search.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "joule/profiles/plan.hpp"
#include "joule/profiles/scalar_search.hpp"
#include "joule/profiles/shape.hpp"

namespace joule::profiles::detail {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kMaxR2 = 64.0;
constexpr double kSearchTol = 1e-6;
constexpr double kOuterTol = 1e-4;

double ratio(double value, double limit) noexcept { return std::isinf(limit) ? 0.0 : value / limit; }

// The smaller positive root of x²(1 − k·x) = c, on (0, 2/(3k)] where the left side increases;
// NaN when c is above its maximum there. Safeguarded Newton from the root's series in
// u = k·√c (x = √c·(1 + u/2 + 5u²/8 + u³ + 231u⁴/128 + 7u⁵/2 + …), u <= 0.385 on the branch).
double cubic_lower_root(double c, double k) noexcept {
  const double top = 2.0 / (3.0 * k);
  if (!(c <= top * top * (1.0 - k * top))) return kNaN;
  if (c <= 0.0) return 0.0;
  const double rc = std::sqrt(c), u = k * rc;
  const double series = 1.0 + u * (0.5 + u * (0.625 + u * (1.0 + u * (231.0 / 128.0 + u * 3.5))));
  double lo = 0.0, hi = top, x = std::min(rc * series, top);
  for (int i = 0; i < 100; ++i) {
    const double f = x * x * (1.0 - k * x) - c;
    if (f == 0.0) return x;
    (f < 0.0 ? lo : hi) = x;
    double next = x - f / (x * (2.0 - 3.0 * k * x));
    if (std::abs(next - x) <= 4e-16 * x) return x;  // within rounding of the root
    // Outside the bracket (a step from rounding noise, or from the flat top): bisect.
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    const bool done = hi - lo <= 4e-16 * hi;
    x = next;
    if (done) break;
  }
  return x;
}

double objective(Kind kind, const Timing& t, const Weights& w) noexcept {
  if (w.cost != nullptr) return w.cost->of(kind, t);
  if (w.vel == 0.0) return w.acc * closed_form_m(kind, t);
  std::array<Piece, kMaxSegments> pieces{};
  const std::size_t n = paper_shape(kind, t, pieces);
  const ShapeMetrics m = measure_shape(std::span(pieces.data(), n));
  return w.acc * m.m + w.vel * m.w;
}

// Minimises the objective of `make(x)` over [lo, hi]; `star` is the unconstrained optimum when it
// has a closed form (NaN when not), which then only needs clamping.
template <typename Make>
Timing minimise_1d(Kind kind, Make make, double lo, double hi, double star, const Weights& w,
                   double tol = 1e-9) noexcept {
  if (w.acceleration_only() && !std::isnan(star)) return make(std::clamp(star, lo, std::max(lo, hi)));
  if (!(hi > lo)) return make(lo);
  const auto best = minimize_bracketed([&](double x) { return objective(kind, make(x), w); }, lo, hi, tol);
  return make(best.x);
}

struct Interval {
  bool ok = false;
  double lo = 0.0, hi = 0.0;
};

Interval trapezoid_interval(const NormLimits& lim) noexcept {
  if (std::isfinite(lim.j)) return {};
  const double hi = std::min(0.5, 1.0 - 1.0 / lim.v);
  double lo = 0.0;
  if (std::isfinite(lim.a)) {
    if (!(lim.a >= 4.0)) return {};
    lo = 2.0 / (lim.a * (1.0 + std::sqrt(1.0 - 4.0 / lim.a)));  // x1(1 − x1) = 1/a, smaller root
  }
  return {hi > 0.0 && lo <= hi, lo, hi};
}

TimingResult trapezoid(const NormLimits& lim, const Weights& w) noexcept {
  const Interval iv = trapezoid_interval(lim);
  if (!iv.ok) return {};
  auto make = [](double x) { return Timing{x, 0.0, 1.0}; };
  return {true, minimise_1d(Kind::kTrapezoid, make, std::max(iv.lo, 1e-300), iv.hi, 1.0 / 3.0, w)};
}

Interval spline_interval(const NormLimits& lim) noexcept {
  const double hi = std::min(0.25, (1.0 - 1.0 / lim.v) / 2.0);
  double lo = 0.0;
  if (std::isfinite(lim.a)) {
    if (!(lim.a >= 8.0)) return {};
    lo = 2.0 / (lim.a * (1.0 + std::sqrt(1.0 - 8.0 / lim.a)));  // x1(1 − 2x1) = 1/a
  }
  if (std::isfinite(lim.j)) {
    const double x = cubic_lower_root(1.0 / lim.j, 2.0);  // x1²(1 − 2x1) = 1/j
    if (std::isnan(x)) return {};
    lo = std::max(lo, x);
  }
  return {hi > 0.0 && lo <= hi, lo, hi};
}

TimingResult spline(const NormLimits& lim, const Weights& w) noexcept {
  const Interval iv = spline_interval(lim);
  if (!iv.ok) return {};
  auto make = [](double x) { return Timing{x, 0.0, 1.0}; };
  return {true, minimise_1d(Kind::kQuadraticSpline, make, std::max(iv.lo, 1e-300), iv.hi, 1.0 / 6.0, w)};
}

// The S-curve family (r2 = 1) and the AS-curve at a fixed r2, over x2. x1 is the paper's floor
// without a jerk limit, else the shortest jerk time the limit allows at x2.
struct Curve {
  const NormLimits& lim;
  double r2;
  double R = 1.0 + r2;  // the acceleration plus deceleration phase is (x1 + x2)·R
  double kappa = 0.0;   // x1·x2·(2 − (x1 + x2)·R) >= kappa holds the jerk limit
  double q_min = 0.0;   // x2·(2 − (x1 + x2)·R) >= q_min holds the acceleration limit

  Curve(const NormLimits& l, double r) : lim(l), r2(r) {
    kappa = std::isfinite(l.j) ? 2.0 * std::max(1.0, 1.0 / (r * r)) / l.j : 0.0;
    q_min = std::isfinite(l.a) ? 2.0 * std::max(1.0, 1.0 / r) / l.a : 0.0;
  }

  double x1(double x2) const noexcept {
    if (kappa == 0.0) return kJerkTimeFloor;
    const double B = 2.0 - x2 * R, Q = kappa / x2;
    const double disc = B * B - 4.0 * R * Q;
    if (!(disc >= 0.0) || !(B > 0.0)) return kNaN;
    return 2.0 * Q / (B + std::sqrt(disc));
  }

  Timing timing(double x2) const noexcept { return {x1(x2), x2, r2}; }

  // d(ln M)/dx2 along the curve, M the closed form (3x2 − x1)/(x2²·d²)·const, d = 2 − (x1 + x2)·R;
  // x1' from differentiating x1·x2·d = kappa (0 without a jerk limit).
  double log_m_slope(double x2) const noexcept {
    const double a = x1(x2), d = 2.0 - (a + x2) * R;
    const double da = kappa == 0.0 ? 0.0 : a * (x2 * R - d) / (x2 * (d - a * R));
    return (3.0 - da) / (3.0 * x2 - a) - 2.0 / x2 + 2.0 * R * (1.0 + da) / d;
  }

  // The x2 of least M on [lo, hi] as the zero of M's slope where M falls and then rises: a few
  // evaluations where the minimiser needs a dozen. The slope is zero at the x1 = x2 end (x1' = −1
  // there), so the falling side is looked for just inside it. NaN when M does not fall from the
  // lower end: the caller then minimises M itself.
  double least_m(double lo, double hi, double tol) const noexcept {
    if (!(hi > lo)) return lo;
    const double in = lo + 1e-6 * (hi - lo);
    const double g_in = log_m_slope(in);
    if (!(g_in < 0.0)) return kNaN;
    const double g_hi = log_m_slope(hi);
    if (std::isnan(g_hi)) return kNaN;
    const double x =
        g_hi <= 0.0 ? hi
                    : find_root_from([this](double x2) { return log_m_slope(x2); }, in, g_in, hi, g_hi, tol, 100).x;
    return closed_form_m(Kind::kAsCurve, timing(lo)) < closed_form_m(Kind::kAsCurve, timing(x)) ? lo : x;
  }

  // The x2 where every limit and the structure hold: x1 <= x2 gives a lower end, the velocity
  // limit and a non-negative cruise an upper end ((x1 + x2) grows with x2 along the curve), and
  // the acceleration limit, x2·(2 − (x1 + x2)·R) >= q_min, an interval in closed form.
  Interval interval() const noexcept {
    Interval b = bounds();
    if (!b.ok || kappa == 0.0) return b;
    const double x1_is_x2 = cubic_lower_root(kappa / 2.0, R);
    if (std::isnan(x1_is_x2)) return {};
    b.lo = std::max(b.lo, x1_is_x2);
    return {b.lo <= b.hi, b.lo, b.hi};
  }

  // Whether interval() is non-empty, without its cubic root: x²(1 − R·x) increases up to
  // 2/(3R), so the x1 = x2 end lies at or below the upper end exactly where that end is past the
  // top of the branch or hi²(1 − R·hi) >= kappa/2.
  bool feasible() const noexcept {
    const Interval b = bounds();
    if (!b.ok || kappa == 0.0) return b.ok;
    const double top = 2.0 / (3.0 * R), c = kappa / 2.0;
    if (!(c <= top * top * (1.0 - R * top))) return false;  // no x1 = x2 at all
    return b.hi >= top || b.hi * b.hi * (1.0 - R * b.hi) >= c;
  }

  // interval() without the jerk limit's x1 = x2 end (the one part that needs a cubic root).
  Interval bounds() const noexcept {
    const double d_max = std::min(1.0, 2.0 - 2.0 / lim.v);  // (x1 + x2)·R at most
    if (!(d_max > 0.0)) return {};
    const double sigma = d_max / R;
    double lo = kJerkTimeFloor, hi = sigma - kJerkTimeFloor;
    if (kappa > 0.0) {
      const double disc = sigma * sigma - 4.0 * kappa / (2.0 - d_max);
      if (!(disc >= 0.0)) return {};
      hi = (sigma + std::sqrt(disc)) / 2.0;
      lo = 0.0;  // the x1 = x2 end comes on top
    }
    if (q_min > 0.0) {
      const Interval a = accel_interval();
      if (!a.ok) return {};
      lo = std::max(lo, a.lo);
      hi = std::min(hi, a.hi);
    }
    return {lo <= hi, lo, hi};
  }

  // The acceleration limit's x2. Without a jerk limit x1 is constant and the margin a concave
  // quadratic in x2. With one, x1·x2·(2 − (x1 + x2)·R) = kappa makes the margin kappa/x1 − q_min,
  // so the limit holds where x1(x2) <= X = kappa/q_min: where R·X² − (2 − x2·R)·X + kappa/x2 <= 0
  // (X between the roots of x1's quadratic), i.e. R·x2² − (2 − R·X)·x2 + kappa/X <= 0, or where
  // x1's vertex (2 − x2·R)/(2R) is at most X, i.e. x2 >= 2/R − 2X.
  Interval accel_interval() const noexcept {
    if (kappa == 0.0) {
      const double b = 2.0 - kJerkTimeFloor * R, disc = b * b - 4.0 * R * q_min;
      if (!(disc >= 0.0)) return {};
      const double root = std::sqrt(disc);
      return {true, 2.0 * q_min / (b + root), (b + root) / (2.0 * R)};
    }
    const double X = kappa / q_min, b = 2.0 - R * X, disc = b * b - 4.0 * R * kappa / X;
    const double vertex_lo = 2.0 / R - 2.0 * X;
    if (!(disc >= 0.0) || !(b > 0.0)) return {true, vertex_lo, kInf};
    const double root = std::sqrt(disc);
    const double h_lo = 2.0 * kappa / X / (b + root), h_hi = (b + root) / (2.0 * R);
    if (vertex_lo <= h_hi) return {true, std::min(h_lo, vertex_lo), kInf};
    return {true, h_lo, h_hi};
  }

  // Energy-optimal x2 on the interval.
  TimingResult best(Kind kind, const Weights& w, double* value = nullptr, double tol = 1e-9) const noexcept {
    const Interval iv = interval();
    if (!iv.ok) return {};
    double star = kNaN;
    if (kappa == 0.0 && r2 == 1.0) {
      // ∂M/∂x2 = 0 with x1 fixed: 9x2² − (3s + 4x1)x2 + 2x1s = 0, s = 1 − x1.
      const double x = kJerkTimeFloor, s = 1.0 - x, b = 3.0 * s + 4.0 * x;
      star = (b + std::sqrt(b * b - 72.0 * x * s)) / 18.0;
    }
    if (w.acceleration_only() && std::isnan(star)) {
      const double x2 = least_m(iv.lo, iv.hi, tol);
      if (!std::isnan(x2)) {
        const Timing t = timing(x2);
        if (value) *value = w.acc * closed_form_m(kind, t);
        return {true, t};
      }
    }
    const Timing t = minimise_1d(
        kind, [this](double x2) { return timing(x2); }, iv.lo, iv.hi, star, w, tol);
    if (value) *value = objective(kind, t, w);
    return {true, t};
  }
};

TimingResult as_curve(const NormLimits& lim, const Weights& w) noexcept {
  if (!Curve(lim, 1.0).interval().ok) return {};  // no r2 helps where the symmetric curve fails
  if (w.acceleration_only() && std::isinf(lim.j)) {
    // With x1 at the floor, ∂M/∂R2 = 0 gives 2s·R2² + 3s·R2 + s − 2 = 0 (s = x1 + x2): R2 in
    // closed form for each x2, one search; taken when no limit binds there.
    const double x1 = kJerkTimeFloor;
    auto make = [x1](double x2) {
      const double s = x1 + x2;
      return Timing{x1, x2, (-3.0 * s + std::sqrt(s * s + 16.0 * s)) / (4.0 * s)};
    };
    const auto best =
        minimize_bracketed([&](double x2) { return closed_form_m(Kind::kAsCurve, make(x2)); }, x1, 0.5 - x1, 1e-11);
    const Timing t = make(best.x);
    if (worst_ratio(Kind::kAsCurve, t, lim) <= 1.0) return {true, t};
  }
  // r2 = e^u. The limits scale with max(1, 1/r2) and max(1, 1/r2²), so the energy has a kink at
  // r2 = 1, and the optimum often sits on it: r2 = 1 is tried first with a step to either side;
  // otherwise Brent searches the falling side, out to the edge of its feasible interval
  // (bisected), where the energy is smooth.
  auto feasible_at = [&](double u) { return Curve(lim, std::exp(u)).feasible(); };
  auto edge = [&](double far) {
    if (feasible_at(far)) return far;
    double in = 0.0, out = far;
    for (int i = 0; i < 30 && std::abs(out - in) > 1e-4; ++i) {
      const double mid = 0.5 * (in + out);
      (feasible_at(mid) ? in : out) = mid;
    }
    return in;
  };
  constexpr double kHuge = std::numeric_limits<double>::max();
  auto energy_at = [&](double u) {
    double value = kHuge;
    return Curve(lim, std::exp(u)).best(Kind::kAsCurve, w, &value, kSearchTol).feasible ? value : kHuge;
  };
  constexpr double kStep = 1e-4;
  double u_best = 0.0, e_best = energy_at(0.0);
  for (const double side : {1.0, -1.0}) {
    if (!(energy_at(side * kStep) < e_best)) continue;
    const double far = edge(side * std::log(kMaxR2));
    const auto found = side > 0.0 ? minimize_bracketed(energy_at, kStep, std::max(kStep, far), kOuterTol)
                                  : minimize_bracketed(energy_at, std::min(-kStep, far), -kStep, kOuterTol);
    if (found.value < e_best) u_best = found.x, e_best = found.value;
  }
  const TimingResult r = Curve(lim, std::exp(u_best)).best(Kind::kAsCurve, w);
  return r.feasible ? r : Curve(lim, 1.0).best(Kind::kAsCurve, w);
}

}  // namespace

Peaks peaks(Kind kind, const Timing& t) noexcept {
  switch (kind) {
    case Kind::kParabolic: return {1.5, 6.0, kInf};
    case Kind::kTrapezoid: {
      const double v = 1.0 / (1.0 - t.x1);
      return {v, v / t.x1, kInf};
    }
    case Kind::kQuadraticSpline: {
      const double v = 1.0 / (1.0 - 2.0 * t.x1), a = v / t.x1;
      return {v, a, a / t.x1};
    }
    case Kind::kSCurve:
    case Kind::kAsCurve: {
      const double r = kind == Kind::kAsCurve ? t.r2 : 1.0;
      const double v = 2.0 / (2.0 - (t.x1 + t.x2) * (1.0 + r));
      const double a = v / t.x2;
      return {v, a * std::max(1.0, 1.0 / r), a / t.x1 * std::max(1.0, 1.0 / (r * r))};
    }
    case Kind::kOptimal: break;
  }
  return {kInf, kInf, kInf};
}

double worst_ratio(Kind kind, const Timing& t, const NormLimits& lim) noexcept {
  const Peaks p = peaks(kind, t);
  double r = std::max({ratio(p.v, lim.v), ratio(p.a, lim.a), ratio(p.j, lim.j)});
  if (kind == Kind::kSCurve) r = std::max({r, t.x1 / t.x2, 2.0 * (t.x1 + t.x2)});
  if (kind == Kind::kAsCurve) r = std::max({r, t.x1 / t.x2, (t.x1 + t.x2) * (1.0 + t.r2)});
  return std::isnan(r) ? kInf : r;
}

bool any_timing(Kind kind, const NormLimits& lim) noexcept {
  switch (kind) {
    case Kind::kParabolic: return std::isinf(lim.j) && lim.v >= 1.5 && lim.a >= 6.0;
    case Kind::kTrapezoid: return trapezoid_interval(lim).ok;
    case Kind::kQuadraticSpline: return spline_interval(lim).ok;
    case Kind::kSCurve:
    case Kind::kAsCurve: return Curve(lim, 1.0).interval().ok;
    case Kind::kOptimal: break;
  }
  return false;
}

TimingResult best_timing(Kind kind, const NormLimits& lim, const Weights& w) noexcept {
  switch (kind) {
    case Kind::kParabolic: return {any_timing(kind, lim), {}};
    case Kind::kTrapezoid: return trapezoid(lim, w);
    case Kind::kQuadraticSpline: return spline(lim, w);
    case Kind::kSCurve: return Curve(lim, 1.0).best(Kind::kSCurve, w);
    case Kind::kAsCurve: return as_curve(lim, w);
    case Kind::kOptimal: break;
  }
  return {};
}

}  // namespace joule::profiles::detail
