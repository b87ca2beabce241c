// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/optimal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "arc.hpp"
#include "joule/profiles/scalar_search.hpp"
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

// The root of an increasing f on [a, b], or the end it is nearest when rounding leaves no sign
// change at an end.
template <typename F>
double clamped_root(F&& f, double a, double b, double tol) noexcept {
  const double fa = f(a), fb = f(b);
  if (fb <= 0.0) return b;
  if (fa >= 0.0) return a;
  return find_root_from(f, a, fa, b, fb, tol).x;
}

// The root of f on [a, b] where f(a) <= 0, or b when f stays below zero.
template <typename F>
double clamped_root_of(F&& f, double a, double b) noexcept {
  const double fa = f(a), fb = f(b);
  if (fb <= 0.0) return b;
  if (fa >= 0.0) return a;
  return find_root_from(f, a, fa, b, fb, 1e-15).x;
}

// With viscous friction (rate κ = bT/J > 0) the singular arc is α'' = κ²α instead of a line
// (its jerk is κ²ω − c, c the position multiplier), steepest where it starts. The acceleration
// phase is: a rise at +J for r (or a jump without a jerk limit), a hold at A for h when it binds,
// and a fall of F down to α = 0 at t0 (1/2, or the start of a cruise at V). The fall is the arc,
// preceded, where the arc alone would start steeper than J, by a bang at −J for g, with the jerk
// continuous where the arc takes over. Each case is one bracketed root (or two nested), every
// state of the arc in closed form.
class FrictionPhase {
 public:
  FrictionPhase(double jn, double kappa) noexcept : jn_(jn), kappa_(kappa) {}

  struct End {
    double v = kNaN, p = kNaN;
  };
  // The bangs before the arc of a fall of F from `peak`: g1 at −J, then g2 at +J (NaN when no
  // fall meets the limits). The optimum is the L2 projection of F(s) = λ(1 − s)/2 − κ²∫ω onto
  // the limits, with F'' = κ²α: on the arc α = F; on a bang the jerk limit's multiplier vanishes
  // at both ends, so ∫(α − F) = 0 over each bang. For one bang ending where the arc starts
  // (acceleration a, jerk j >= −J) that is
  //     12(J + j) = κ² g (4a + J g)
  // (κ = 0: the jerk is continuous); below the g where the arc's own jerk reaches −J the arc
  // breaks the limit, above it the condition has its first root. With strong friction and a low
  // jerk limit that root passes α = 0 so far that the arc would rise back steeper than +J: then
  // a bang at +J (g2) brings α back up to where the arc starts, each bang with its own condition.
  struct Fall {
    double g1 = 0.0, g2 = 0.0;
  };
  Fall fall(double F, double peak) const noexcept {
    if (std::isinf(jn_) || peak * arc_jerk(F) <= jn_) return {};
    const double g1 = one_bang(F, peak);
    if (share(F, peak, g1, 0.0) >= -1.0 - 1e-9) return {g1, 0.0};
    // Two bangs: for each g1 (α down to a1 = peak − J·g1 < 0) the +J bang's condition gives g2;
    // the −J bang's condition then gives g1.
    auto g2_for = [&](double x) { return second_bang(F, peak, x); };
    auto first_condition = [&](double x) { return bang_integrals(F, peak, x, g2_for(x)).first; };
    const double lo = std::min(F, peak / jn_), hi = F * (1.0 - 1e-12);
    const double x = first_root(first_condition, lo, hi);
    if (std::isnan(x)) return {kNaN, kNaN};
    return {x, g2_for(x)};
  }
  // The state at t0 of a rise r, hold h at `peak`, and a fall of F.
  End end(double r, double h, double F, double peak) const noexcept {
    const double vr = std::isinf(jn_) ? 0.0 : jn_ * r * r / 2.0, pr = std::isinf(jn_) ? 0.0 : jn_ * r * r * r / 6.0;
    double v = vr + peak * h, p = pr + vr * h + peak * h * h / 2.0, a = peak;
    const Fall f = fall(F, peak);
    if (std::isnan(f.g1) || std::isnan(f.g2)) return {};
    for (const auto& [g, j] : {std::pair{f.g1, -jn_}, std::pair{f.g2, jn_}}) {
      if (!(g > 0.0)) continue;
      p += v * g + a * g * g / 2.0 + j * g * g * g / 6.0;
      v += a * g + j * g * g / 2.0;
      a += j * g;
    }
    const double d = F - f.g1 - f.g2;
    const detail::ArcState arc = d > 0.0 ? detail::Arc(kappa_, d, 0.0, 1.0, 0.0).at(d) : detail::ArcState{};
    return {v + a * arc.velocity, p + v * d + a * arc.position};
  }
  OptimalShape assemble(double r, double h, double F, double peak) const noexcept {
    OptimalShape s;
    const Fall f = fall(F, peak);
    if (std::isnan(f.g1) || std::isnan(f.g2)) return s;
    std::size_t n = 0;
    if (r > 0.0) s.pieces[n++] = {r, 0.0, jn_};
    if (h > 0.0) s.pieces[n++] = {h, peak, 0.0};
    double a = peak;
    if (f.g1 > 0.0) {
      s.pieces[n++] = {f.g1, a, -jn_};
      a -= jn_ * f.g1;
    }
    if (f.g2 > 0.0) {
      s.pieces[n++] = {f.g2, a, jn_};
      a += jn_ * f.g2;
    }
    const double d = F - f.g1 - f.g2;
    if (d > 0.0) s.pieces[n++] = {d, a, 0.0, kappa_, 0.0};
    const std::size_t accel_count = n;
    const double t0 = r + h + F, cruise = 1.0 - 2.0 * t0;
    if (cruise > 0.0) s.pieces[n++] = {cruise, 0.0, 0.0};
    s.count = append_mirror(std::span(s.pieces.data(), accel_count), s.pieces, n);
    s.feasible = true;
    s.c = a * arc_jerk(d);
    s.timing = {r, t0, 1.0};
    return s;
  }

 private:
  // The arc's steepest jerk (at its start) over d, per unit starting acceleration.
  double arc_jerk(double d) const noexcept {
    return d > 0.0 ? std::abs(detail::Arc(kappa_, d, 0.0, 1.0, 0.0).at(0.0).jerk) : kInf;
  }
  // The arc's starting jerk after the bangs, as a share of −J (negative: the arc rises).
  double share(double F, double peak, double g1, double g2) const noexcept {
    const double a = peak - jn_ * g1 + jn_ * g2, d = F - g1 - g2;
    if (d <= 0.0) return a > 0.0 ? kInf : a < 0.0 ? -kInf : 0.0;
    return a * arc_jerk(d) / jn_;
  }
  // ∫(α − F) over the −J bang and over the +J bang, from the arc's start backwards: there D =
  // α − F is 0 and D' = F' − α' (F' is the arc's jerk), D'' = −κ²α on a bang, and D' steps by
  // the change of jerk between the bangs.
  std::pair<double, double> bang_integrals(double F, double peak, double g1, double g2) const noexcept {
    const double a_s = peak - jn_ * g1 + jn_ * g2, j_s = -jn_ * share(F, peak, g1, g2), k2 = kappa_ * kappa_;
    double D = 0.0, D1 = j_s - (g2 > 0.0 ? jn_ : -jn_), A = a_s, second = 0.0;
    if (g2 > 0.0) {  // backwards over the +J bang: α = A − J·τ
      const double u = jn_, g = g2;
      second = D * g + D1 * g * g / 2.0 - k2 * (A * g * g * g / 6.0 - u * g * g * g * g / 24.0);
      D += D1 * g - k2 * (A * g * g / 2.0 - u * g * g * g / 6.0);
      D1 += -k2 * (A * g - u * g * g / 2.0) + 2.0 * jn_;  // into the −J bang: α' from +J to −J
      A -= u * g;
    }
    const double u = -jn_, g = g1;
    const double first = D * g + D1 * g * g / 2.0 - k2 * (A * g * g * g / 6.0 - u * g * g * g * g / 24.0);
    return {first, second};
  }
  // The −J bang alone: the first root of its condition above where the arc's jerk is within −J.
  double one_bang(double F, double peak) const noexcept {
    // (Where rounding leaves a sliver of arc at α = 0, the fall is the bang alone.)
    const double g_zero = std::min(F, peak / jn_);
    const double g_cont = clamped_root_of([&](double g) { return 1.0 - share(F, peak, g, 0.0); }, 0.0, g_zero);
    const double g =
        first_root([&](double x) { return bang_integrals(F, peak, x, 0.0).first; }, g_cont, F * (1.0 - 1e-12));
    return std::isnan(g) ? F * (1.0 - 1e-12) : g;
  }
  // The +J bang after a −J bang g1 that took α below 0: the first root of its condition above
  // where the arc's rising jerk is within +J.
  double second_bang(double F, double peak, double g1) const noexcept {
    const double left = F - g1;
    if (!(left > 0.0) || peak - jn_ * g1 >= 0.0) return 0.0;
    const double g_cont = clamped_root_of([&](double x) { return 1.0 + share(F, peak, g1, x); }, 0.0, left);
    const double g =
        first_root([&](double x) { return -bang_integrals(F, peak, g1, x).second; }, g_cont, left * (1.0 - 1e-12));
    return std::isnan(g) ? kNaN : g;
  }
  // The first sign change of f from below on [lo, hi] (32 steps, then bracketed); NaN if none.
  template <typename Fn>
  static double first_root(Fn&& f, double lo, double hi) noexcept {
    double a = lo, fa = f(a);
    if (fa >= 0.0) return a;
    for (int k = 1; k <= 32; ++k) {
      const double b = lo + (hi - lo) * k / 32.0, fb = f(b);
      if (fb >= 0.0) return find_root_from(f, a, fa, b, fb, 1e-15).x;
      a = b;
      fa = fb;
    }
    return kNaN;
  }
  double jn_, kappa_;
};

// The cases of the optimum with friction, in the order friction_general tries them: without a
// cruise (t0 = 1/2), a cruise at vn without a plateau of acceleration, a cruise with one. Where
// the fall has no valid structure (the peak is so high that the arc would rise back steeper than
// J) the searches treat it as too far: they stop at the edge, and accept() checks. Every case's
// answer is checked: the move ends at 1 and the peaks are within the limits.
class FrictionCases {
 public:
  FrictionCases(double vn, double an, double jn, double kappa) noexcept
      : vn_(vn),
        an_(an),
        jn_(jn),
        ph_(jn, kappa),
        j_inf_(std::isinf(jn)),
        a_inf_(std::isinf(an)),
        rho_(j_inf_ || a_inf_ ? 0.0 : an / jn) {}

  // t0 = 1/2: p(1/2) = 1/2. Nothing when its velocity passes vn (a cruise is needed).
  std::optional<OptimalShape> without_cruise() const noexcept {
    double r = 0.0, h = 0.0, d = 0.5, peak = kNaN;
    if (j_inf_) {
      peak = 0.5 / ph_.end(0.0, 0.0, 0.5, 1.0).p;
    } else {
      // r <= 1/4: the fall needs at least as long as the rise (a bang down at −J).
      const auto root =
          find_root([&](double x) { return over(ph_.end(x, 0.0, 0.5 - x, jn_ * x).p - 0.5); }, 0.0, 0.25, kTol);
      if (!std::isnan(root.x)) {
        r = root.x;
        d = 0.5 - r;
        peak = jn_ * r;
      }
    }
    if (!(peak <= an_ * kSlack) && !a_inf_ && 2.0 * rho_ <= 0.5) {  // the plateau binds
      const auto root = find_root([&](double x) { return over(ph_.end(rho_, x, 0.5 - rho_ - x, an_).p - 0.5); }, 0.0,
                                  0.5 - 2.0 * rho_, kTol);
      if (!std::isnan(root.x)) {
        r = rho_;
        h = root.x;
        d = 0.5 - rho_ - h;
        peak = an_;
      }
    }
    if (std::isnan(peak)) return OptimalShape{};
    if (ph_.end(r, h, d, peak).v <= vn_) return accept(r, h, d, peak);
    return std::nullopt;
  }

  // A cruise at vn from t0, without a plateau: for each t0 the rise reaches vn there, and
  // 2p(t0) + vn(1 − 2t0) = 1. Nothing when the peak it needs is above A.
  std::optional<OptimalShape> cruise_without_plateau() const noexcept {
    const double lo = j_inf_ ? 1e-12 : 2.0 * std::sqrt(vn_ / jn_);  // a jump, or a triangle at ±J
    if (!(lo < 0.5)) return std::nullopt;
    auto gap = [&](double t0) {
      const double x = rise_for(t0);
      return j_inf_ ? cruise_gap(t0, 0.0, 0.0, x) : cruise_gap(t0, x, 0.0, jn_ * x);
    };
    const auto root = find_root(gap, lo, 0.5, kTol);
    if (std::isnan(root.x)) return std::nullopt;
    const double t0 = root.x, x = rise_for(t0);
    const double r = j_inf_ ? 0.0 : x, peak = j_inf_ ? x : jn_ * x;
    if (peak <= an_ * kSlack) return accept(r, 0.0, t0 - r, peak);
    return std::nullopt;
  }

  // With the plateau: its hold h reaches vn at t0 (v rises with h: the hold gains A per unit, the
  // shorter fall loses at most A/2).
  OptimalShape cruise_with_plateau() const noexcept {
    auto hold_for = [&](double t0) {
      return clamped_root([&](double x) { return over(ph_.end(rho_, x, t0 - rho_ - x, an_).v - vn_); }, 0.0,
                          t0 - 2.0 * rho_, kTol);
    };
    const double lo = vn_ / an_ + rho_;  // rise, hold and a bang down at −J reach vn
    if (!(lo < 0.5)) return {};
    // ... up to where the fall from A alone reaches vn (later, the peak is below A: no plateau).
    double hi = 0.5;
    if (ph_.end(rho_, 0.0, 0.5 - rho_, an_).v > vn_)
      hi = clamped_root([&](double t0) { return over(ph_.end(rho_, 0.0, t0 - rho_, an_).v - vn_); }, lo, 0.5, kTol);
    const auto root = find_root([&](double t0) { return cruise_gap(t0, rho_, hold_for(t0), an_); }, lo, hi, kTol);
    if (std::isnan(root.x)) return {};
    const double t0 = root.x, h = hold_for(t0);
    return accept(rho_, h, t0 - rho_ - h, an_);
  }

 private:
  static constexpr double kTol = 1e-15, kSlack = 1.0 + 1e-9;
  static double over(double gap) noexcept { return std::isnan(gap) ? 1.0 : gap; }

  OptimalShape accept(double r, double h, double d, double peak) const noexcept {
    if (!(peak <= an_ * kSlack) || h < 0.0 || d < 0.0) return {};
    const double t0 = r + h + d;
    const FrictionPhase::End e = ph_.end(r, h, d, peak);
    if (!(e.v <= vn_ * kSlack) || !(std::abs(2.0 * e.p + e.v * (1.0 - 2.0 * t0) - 1.0) <= 1e-9)) return {};
    OptimalShape shape = ph_.assemble(r, h, d, peak);
    const ShapeMetrics m = measure_shape(std::span(shape.pieces.data(), shape.count));
    if (!(m.peak_velocity <= vn_ * kSlack && m.peak_acceleration <= an_ * kSlack && m.peak_jerk <= jn_ * kSlack))
      return {};  // (an overshooting velocity above the limit: a structure not built here)
    return shape;
  }
  double cruise_gap(double t0, double r, double h, double peak) const noexcept {
    return over(2.0 * ph_.end(r, h, t0 - r - h, peak).p + vn_ * (1.0 - 2.0 * t0) - 1.0);
  }
  // Without a plateau: the rise r (or, without a jerk limit, the peak) that reaches vn at t0.
  double rise_for(double t0) const noexcept {
    if (j_inf_) return vn_ / ph_.end(0.0, 0.0, t0, 1.0).v;
    return clamped_root([&](double x) { return over(ph_.end(x, 0.0, t0 - x, jn_ * x).v - vn_); }, 0.0, t0 / 2.0, kTol);
  }

  double vn_, an_, jn_;
  FrictionPhase ph_;
  bool j_inf_, a_inf_;
  double rho_;  // the rise to the plateau
};

OptimalShape friction_general(double vn, double an, double jn, double kappa) noexcept {
  const FrictionCases cases(vn, an, jn, kappa);
  if (auto shape = cases.without_cruise()) return *shape;
  if (!(vn > 1.0)) return {};
  if (auto shape = cases.cruise_without_plateau()) return *shape;
  if (std::isinf(an)) return {};
  return cases.cruise_with_plateau();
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

OptimalShape solve_friction_optimal_shape(double vn, double an, double jn, double kappa) noexcept {
  if (!(kappa > 0.0)) return solve_optimal_shape(vn, an, jn);
  if (!(vn > 0.0) || !(an > 0.0) || !(jn > 0.0) || !std::isfinite(kappa)) return {};
  return friction_general(vn, an, jn, std::min(kappa, kMaxRate));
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
