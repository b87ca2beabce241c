// SPDX-License-Identifier: Apache-2.0
// Plans from any state (from_state.hpp): the acceleration is clamp(ℓ(t), L(t), U(t)), a piecewise
// linear function whose nodes are the crossings of ℓ's pieces with the envelope's lines; its
// moments are exact sums over those pieces.
#include "joule/profiles/from_state.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "joule/profiles/scalar_search.hpp"

namespace joule::profiles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Line {
  double p = 0.0, q = 0.0;  // p + q·t
  double at(double t) const noexcept { return p + q * t; }
};

constexpr std::size_t kMaxEnvelopePieces = 16;

double crossing(const Line& x, const Line& y) noexcept { return x.q != y.q ? (y.p - x.p) / (x.q - y.q) : -1.0; }

// The bounds the jerk limit (from a0 at 0, to 0 at T) and the acceleration limit leave. Over
// (0, T) they are split once, where any two of their lines cross, into pieces on each of which
// one line bounds α above and one below (or none: no limit on that side).
struct Envelope {
  std::array<Line, 3> up{}, dn{};
  std::size_t n_up = 0, n_dn = 0;
  std::array<double, kMaxEnvelopePieces + 1> at_t{};  // the pieces' ends: 0 = at_t[0] < ... < at_t[pieces] = T
  std::array<std::int8_t, kMaxEnvelopePieces> upper_line{}, lower_line{};  // -1: none
  std::size_t pieces = 0;
  double upper(double t) const noexcept {
    double u = kInf;
    for (std::size_t i = 0; i < n_up; ++i) u = std::min(u, up[i].at(t));
    return u;
  }
  double lower(double t) const noexcept {
    double l = -kInf;
    for (std::size_t i = 0; i < n_dn; ++i) l = std::max(l, dn[i].at(t));
    return l;
  }
};

Envelope envelope_of(double a0, double T, const Limits& lim) noexcept {
  Envelope e;
  if (lim.has_jerk()) {
    const double j = lim.jerk;
    e.up[e.n_up++] = {a0, j};
    e.up[e.n_up++] = {j * T, -j};
    e.dn[e.n_dn++] = {a0, -j};
    e.dn[e.n_dn++] = {-j * T, j};
  }
  if (lim.has_acceleration()) {
    e.up[e.n_up++] = {lim.acceleration, 0.0};
    e.dn[e.n_dn++] = {-lim.acceleration, 0.0};
  }
  std::array<Line, 6> lines{};
  std::size_t nl = 0;
  for (std::size_t i = 0; i < e.n_up; ++i) lines[nl++] = e.up[i];
  for (std::size_t i = 0; i < e.n_dn; ++i) lines[nl++] = e.dn[i];
  std::array<double, kMaxEnvelopePieces> cut{};
  std::size_t n = 0;
  for (std::size_t i = 0; i < nl; ++i) {
    for (std::size_t k = i + 1; k < nl; ++k) {
      const double t = crossing(lines[i], lines[k]);
      if (t > 0.0 && t < T && n < cut.size() - 1) cut[n++] = t;
    }
  }
  for (std::size_t i = 1; i < n; ++i) {  // insertion sort: a handful of crossings
    const double v = cut[i];
    std::size_t k = i;
    for (; k > 0 && cut[k - 1] > v; --k) cut[k] = cut[k - 1];
    cut[k] = v;
  }
  e.at_t[0] = 0.0;
  e.pieces = 0;
  for (std::size_t i = 0; i <= n; ++i) {
    const double end = i < n ? cut[i] : T;
    if (i < n && end - e.at_t[e.pieces] <= 1e-14 * T) continue;
    const double mid = 0.5 * (e.at_t[e.pieces] + end);
    std::int8_t u = -1, d = -1;
    for (std::size_t k = 0; k < e.n_up; ++k) {
      if (u < 0 || e.up[k].at(mid) < e.up[static_cast<std::size_t>(u)].at(mid)) u = static_cast<std::int8_t>(k);
    }
    for (std::size_t k = 0; k < e.n_dn; ++k) {
      if (d < 0 || e.dn[k].at(mid) > e.dn[static_cast<std::size_t>(d)].at(mid)) d = static_cast<std::int8_t>(k);
    }
    if (e.pieces > 0 && e.upper_line[e.pieces - 1] == u && e.lower_line[e.pieces - 1] == d) {
      e.at_t[e.pieces] = end;  // the same two lines bound on: one piece
      continue;
    }
    e.upper_line[e.pieces] = u;
    e.lower_line[e.pieces] = d;
    e.at_t[++e.pieces] = end;
  }
  return e;
}

// The multiplier: affine (one piece), or zero over [ta, tb] with slope s on either side.
struct Multiplier {
  std::array<Line, 3> piece{};
  std::array<double, 2> breaks{};
  std::size_t n_breaks = 0;
  double at(double t) const noexcept {
    std::size_t k = 0;
    while (k < n_breaks && t >= breaks[k]) ++k;
    return piece[k].at(t);
  }
};

Multiplier affine(double c0, double c1) noexcept {
  Multiplier m;
  m.piece[0] = {c0, c1};
  return m;
}

Multiplier cruise(double s, double ta, double tb) noexcept {
  Multiplier m;
  m.piece[0] = {-s * ta, s};
  m.piece[1] = {0.0, 0.0};
  m.piece[2] = {-s * tb, s};
  m.breaks = {ta, tb};
  m.n_breaks = 2;
  return m;
}

constexpr std::size_t kMaxNodes = 48;

// α at the nodes of [0, T]; linear between them. `free` marks the pieces where α = ℓ.
struct Nodes {
  std::array<double, kMaxNodes> t{}, a{};
  std::array<bool, kMaxNodes> free{};
  std::size_t n = 0;
};

// The nodes, piece by piece of the envelope and of the multiplier: within each, α is ℓ, the upper
// line or the lower one, changing only where ℓ crosses one of those two lines; no search, no sort.
void nodes_of(const Envelope& e, const Multiplier& m, double T, double a0, bool jerk_limited, Nodes& out) noexcept {
  out.n = 0;
  double last = 0.0;  // the latest node
  const double merge = 1e-14 * T;
  // α and whether ℓ is strictly inside, with the lines of one piece (nullptr: no bound).
  const auto alpha = [](const Line& l, const Line* up, const Line* dn, double t) {
    const double lo = dn != nullptr ? dn->at(t) : -kInf;
    const double hi = std::max(lo, up != nullptr ? up->at(t) : kInf);
    return std::clamp(l.at(t), lo, hi);
  };
  const auto inside = [](const Line& l, const Line* up, const Line* dn, double t) {
    const double v = l.at(t);
    return (dn == nullptr || v > dn->at(t)) && (up == nullptr || v < up->at(t));
  };
  std::size_t k = 0;  // the multiplier's piece
  bool first = true;
  for (std::size_t i = 0; i < e.pieces; ++i) {
    const Line* up = e.upper_line[i] >= 0 ? &e.up[static_cast<std::size_t>(e.upper_line[i])] : nullptr;
    const Line* dn = e.lower_line[i] >= 0 ? &e.dn[static_cast<std::size_t>(e.lower_line[i])] : nullptr;
    double s0 = e.at_t[i];
    const double e1 = e.at_t[i + 1];
    while (s0 < e1) {
      while (k < m.n_breaks && m.breaks[k] <= s0) ++k;
      const Line& l = m.piece[k];
      const double s1 = k < m.n_breaks ? std::min(e1, m.breaks[k]) : e1;
      if (first) {
        out.t[0] = 0.0;
        out.a[0] = jerk_limited ? a0 : alpha(l, up, dn, 0.0);
        out.n = 1;
        first = false;
      }
      // ℓ's crossings with the piece's two lines, in order, then the piece's end.
      std::array<double, 3> c{kInf, kInf, s1};
      if (up != nullptr) {
        const double t = crossing(l, *up);
        if (t > s0 && t < s1) c[0] = t;
      }
      if (dn != nullptr) {
        const double t = crossing(l, *dn);
        if (t > s0 && t < s1) c[1] = t;
      }
      if (c[1] < c[0]) std::swap(c[0], c[1]);
      for (const double t : c) {
        if (!(t < kInf)) continue;
        if (t >= T) break;  // the end is added below
        if (t - last <= merge || out.n >= kMaxNodes - 1) continue;
        out.free[out.n - 1] = inside(l, up, dn, 0.5 * (last + t));
        out.t[out.n] = t;
        out.a[out.n++] = alpha(l, up, dn, t);
        last = t;
      }
      if (s1 >= T) {
        if (T - last <= merge && out.n > 1) {
          --out.n;
          last = out.t[out.n - 1];
        }
        out.free[out.n - 1] = inside(l, up, dn, 0.5 * (last + T));
        out.t[out.n] = T;
        out.a[out.n++] = jerk_limited ? 0.0 : alpha(l, up, dn, T);
      }
      s0 = s1;
    }
  }
}

struct Moments {
  double dv = 0.0;  // ∫α
  double dp = 0.0;  // ∫(T − t)α: the position made up beyond v0·T
  // Over the free pieces: ∫1, ∫t, ∫(T − t), ∫t(T − t) (the Jacobian of (dv, dp) in (c0, c1)).
  double f0 = 0.0, f1 = 0.0, g0 = 0.0, g1 = 0.0;
};

Moments moments_of(const Nodes& x, double T, double from = 0.0, double to = kInf) noexcept {
  Moments r;
  for (std::size_t i = 0; i + 1 < x.n; ++i) {
    double t0 = x.t[i], t1 = x.t[i + 1], a0 = x.a[i], a1 = x.a[i + 1];
    if (t1 <= from || t0 >= to) continue;
    const double slope = (a1 - a0) / (t1 - t0);
    if (t0 < from) {
      a0 += slope * (from - t0);
      t0 = from;
    }
    if (t1 > to) {
      a1 -= slope * (t1 - to);
      t1 = to;
    }
    const double d = t1 - t0, g0 = T - t0, g1 = T - t1;
    r.dv += d * (a0 + a1) / 2.0;
    r.dp += d / 6.0 * (2.0 * g0 * a0 + g0 * a1 + g1 * a0 + 2.0 * g1 * a1);
    if (x.free[i]) {
      r.f0 += d;
      r.f1 += d * (t0 + t1) / 2.0;
      r.g0 += d * (g0 + g1) / 2.0;
      r.g1 += d / 6.0 * (2.0 * t0 * g0 + t0 * g1 + t1 * g0 + 2.0 * t1 * g1);
    }
  }
  return r;
}

// ∫1, ∫t and ∫t² over the intervals added.
struct FreeSums {
  double t0 = 0.0, t1 = 0.0, t2 = 0.0;
  void add(double a, double b) noexcept {
    t0 += b - a;
    t1 += (b * b - a * a) / 2.0;
    t2 += (b * b * b - a * a * a) / 3.0;
  }
};
// In one pass: ∫α over [0, ta] and over [tb, T], ∫(T − t)α over [0, T], and for the Jacobian ∫1,
// ∫t, ∫t² over the free pieces within [0, ta] and within [tb, T].
struct CruiseMoments {
  double dv_before = 0.0, dv_after = 0.0, dp = 0.0;
  FreeSums free_before, free_after;
};
CruiseMoments cruise_moments(const Nodes& x, double T, double ta, double tb) noexcept {
  CruiseMoments r;
  // ∫α over [lo, hi] within a piece from (t0, a0) at slope k.
  const auto part = [](double t0, double a0, double k, double lo, double hi) {
    return (hi - lo) * (a0 + k * (0.5 * (lo + hi) - t0));
  };
  for (std::size_t i = 0; i + 1 < x.n; ++i) {
    const double t0 = x.t[i], t1 = x.t[i + 1], a0 = x.a[i], a1 = x.a[i + 1];
    const double d = t1 - t0, g0 = T - t0, g1 = T - t1;
    r.dp += d / 6.0 * (2.0 * g0 * a0 + g0 * a1 + g1 * a0 + 2.0 * g1 * a1);
    if (!(d > 0.0)) continue;
    const double k = (a1 - a0) / d;
    if (t0 < ta) {
      r.dv_before += t1 <= ta ? d * (a0 + a1) / 2.0 : part(t0, a0, k, t0, ta);
      if (x.free[i]) r.free_before.add(t0, std::min(t1, ta));
    }
    if (t1 > tb) {
      r.dv_after += t0 >= tb ? d * (a0 + a1) / 2.0 : part(t0, a0, k, tb, t1);
      if (x.free[i]) r.free_after.add(std::max(t0, tb), t1);
    }
  }
  return r;
}

// The lowest and highest v over the nodes (v0 + ∫α), with the extrema inside pieces.
void velocity_range(const Nodes& x, double v0, double& lo, double& hi) noexcept {
  double v = v0;
  lo = hi = v0;
  for (std::size_t i = 0; i + 1 < x.n; ++i) {
    const double d = x.t[i + 1] - x.t[i], a0 = x.a[i], a1 = x.a[i + 1];
    if (a0 * a1 < 0.0) {
      const double tau = d * a0 / (a0 - a1), ve = v + tau * a0 / 2.0;
      lo = std::min(lo, ve);
      hi = std::max(hi, ve);
    }
    v += d * (a0 + a1) / 2.0;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
}

double peak_speed(const Nodes& x, double v0) noexcept {
  double lo = 0.0, hi = 0.0;
  velocity_range(x, v0, lo, hi);
  return std::max(-lo, hi);
}

struct Problem {
  double v0, a0, T, dv, dp;  // dv = v1 − v0, dp = θ − v0·T
  Limits lim;
  Envelope env;
  bool jerk_limited;
  double scale_v, scale_p;  // for the residuals
};

Problem problem_of(double v0, double a0, double theta, double v1, double T, const Limits& lim) noexcept {
  Problem p{v0, a0, T, v1 - v0, theta - v0 * T, lim, envelope_of(a0, T, lim), lim.has_jerk(), 0.0, 0.0};
  p.scale_v = std::max({std::abs(v0), std::abs(v1), std::abs(p.dp) / T, 1e-12});
  if (lim.has_velocity()) p.scale_v = std::min(p.scale_v, lim.velocity);
  p.scale_p = std::max({std::abs(theta), p.scale_v * T, 1e-12});
  return p;
}

Moments evaluate(const Problem& p, const Multiplier& m, Nodes& x) noexcept {
  nodes_of(p.env, m, p.T, p.a0, p.jerk_limited, x);
  return moments_of(x, p.T);
}

bool converged(const Problem& p, const Moments& r, double tolerance = 1e-11) noexcept {
  return std::abs(r.dv - p.dv) <= tolerance * p.scale_v && std::abs(r.dp - p.dp) <= tolerance * p.scale_p;
}

// The slope bound of an affine multiplier: the jerk limit, or (without one) steep enough to be a
// step at the pieces' resolution.
double slope_bound(const Problem& p) noexcept {
  if (p.jerk_limited) return p.lim.jerk;
  const double a = p.lim.has_acceleration() ? p.lim.acceleration : p.scale_v / p.T;
  return 1e9 * a / p.T;
}

// c0 such that ∫α = dv at slope c1 (∫α rises with c0): bracketed.
double c0_for(const Problem& p, double c1, Nodes& x) noexcept {
  const double amax = (p.lim.has_acceleration() ? p.lim.acceleration : 0.0) + std::abs(p.a0) +
                      std::abs(p.dv) / p.T * 4.0 + std::abs(c1) * p.T + 1.0;
  const auto f = [&](double c0) { return evaluate(p, affine(c0, c1), x).dv - p.dv; };
  const SearchResult r = find_root(f, -amax - std::abs(c1) * p.T, amax + std::abs(c1) * p.T, 1e-13 * amax, 200);
  return r.x;
}

// |(x, y)|: the scaled residuals are moderate, where std::hypot's care costs a tenth of a plan.
double norm2(double x, double y) noexcept {
  const double n = std::sqrt(x * x + y * y);
  return std::isfinite(n) ? n : std::hypot(x, y);
}

// The affine family by safeguarded Newton; false when it did not converge (or no affine ℓ fits).
bool solve_affine(const Problem& p, double& c0, double& c1, Nodes& x) noexcept {
  const double T = p.T, smax = slope_bound(p);
  // The unconstrained optimum (α linear) as the start.
  c1 = std::clamp((p.dv * T / 2.0 - p.dp) * 12.0 / (T * T * T), -smax, smax);
  c0 = p.dv / T - c1 * T / 2.0;
  Moments r = evaluate(p, affine(c0, c1), x);
  for (int iter = 0; iter < 40; ++iter) {
    if (converged(p, r)) return true;
    const double ev = r.dv - p.dv, ep = r.dp - p.dp;
    const double det = r.f0 * r.g1 - r.f1 * r.g0;
    double d0, d1;
    if (std::abs(det) > 1e-14 * std::max(1e-300, r.f0 * r.g1)) {
      d0 = -(r.g1 * ev - r.f1 * ep) / det;
      d1 = -(-r.g0 * ev + r.f0 * ep) / det;
    } else if (r.f0 > 0.0) {
      d0 = -ev / r.f0;
      d1 = 0.0;
    } else {
      return false;
    }
    const double norm0 = norm2(ev / p.scale_v, ep / p.scale_p);
    double step = 1.0;
    bool improved = false;
    for (std::size_t k = 0; k < 30; ++k, step *= 0.5) {
      const double n0 = c0 + step * d0, n1 = std::clamp(c1 + step * d1, -smax, smax);
      const Moments rn = evaluate(p, affine(n0, n1), x);
      if (norm2((rn.dv - p.dv) / p.scale_v, (rn.dp - p.dp) / p.scale_p) < norm0) {
        c0 = n0;
        c1 = n1;
        r = rn;
        improved = true;
        break;
      }
    }
    if (!improved) return false;
  }
  return converged(p, r);
}

// The fallback: for each slope the c0 that makes up the velocity, then the slope that makes up
// the position (∫(T − t)α falls as the slope rises). False when no slope within the bound does.
bool solve_affine_nested(const Problem& p, double& c0, double& c1, Nodes& x) noexcept {
  const double smax = slope_bound(p);
  const auto g = [&](double s) {
    const double c = c0_for(p, s, x);
    return evaluate(p, affine(c, s), x).dp - p.dp;
  };
  const double glo = g(-smax), ghi = g(smax);
  if (glo < -1e-11 * p.scale_p || ghi > 1e-11 * p.scale_p) return false;
  const SearchResult r = find_root_from(g, -smax, glo, smax, ghi, 1e-15 * smax, 300);
  if (std::isnan(r.x)) return false;
  c1 = r.x;
  c0 = c0_for(p, c1, x);
  return converged(p, evaluate(p, affine(c0, c1), x));
}

// m·d = −r for the Newton step on (s, ta, tb), by elimination with partial pivoting. A zero row
// of a ramp's velocity (row 0: before the cruise, 1: after it) takes that ramp's time (column 1,
// 2) out: d is 0 there. False when what is left is singular.
bool solve_reduced(const double (&m)[3][3], const std::array<double, 3>& r, std::array<double, 3>& d) noexcept {
  std::array<int, 3> rows{}, cols{};
  int n = 0, nc = 0;
  for (int i = 0; i < 3; ++i) {
    const bool zero = i < 2 && m[i][0] == 0.0 && m[i][1] == 0.0 && m[i][2] == 0.0;
    if (!zero) rows[static_cast<std::size_t>(n++)] = i;
  }
  for (int j = 0; j < 3; ++j) {
    const bool dropped = (j == 1 && m[0][0] == 0.0 && m[0][1] == 0.0 && m[0][2] == 0.0) ||
                         (j == 2 && m[1][0] == 0.0 && m[1][1] == 0.0 && m[1][2] == 0.0);
    if (!dropped) cols[static_cast<std::size_t>(nc++)] = j;
  }
  d = {0.0, 0.0, 0.0};
  if (n != nc || n == 0) return false;
  if (n == 3) {  // the usual case, by Cramer's rule
    const auto det3 = [](double a, double b, double c, double e, double f, double g, double h, double i, double k) {
      return a * (f * k - g * i) - b * (e * k - g * h) + c * (e * i - f * h);
    };
    const double det = det3(m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]);
    if (!(std::abs(det) > 1e-300)) return false;
    d[0] = det3(-r[0], m[0][1], m[0][2], -r[1], m[1][1], m[1][2], -r[2], m[2][1], m[2][2]) / det;
    d[1] = det3(m[0][0], -r[0], m[0][2], m[1][0], -r[1], m[1][2], m[2][0], -r[2], m[2][2]) / det;
    d[2] = det3(m[0][0], m[0][1], -r[0], m[1][0], m[1][1], -r[1], m[2][0], m[2][1], -r[2]) / det;
    return true;
  }
  double a[3][4] = {};
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) a[i][j] = m[rows[static_cast<std::size_t>(i)]][cols[static_cast<std::size_t>(j)]];
    a[i][n] = -r[static_cast<std::size_t>(rows[static_cast<std::size_t>(i)])];
  }
  for (int c = 0; c < n; ++c) {
    int pivot = c;
    for (int i = c + 1; i < n; ++i) {
      if (std::abs(a[i][c]) > std::abs(a[pivot][c])) pivot = i;
    }
    if (!(std::abs(a[pivot][c]) > 1e-300)) return false;
    for (int j = 0; j <= n; ++j) std::swap(a[c][j], a[pivot][j]);
    for (int i = c + 1; i < n; ++i) {
      const double f = a[i][c] / a[c][c];
      for (int j = c; j <= n; ++j) a[i][j] -= f * a[c][j];
    }
  }
  for (int c = n - 1; c >= 0; --c) {
    double v = a[c][n];
    for (int j = c + 1; j < n; ++j) v -= a[c][j] * d[static_cast<std::size_t>(cols[static_cast<std::size_t>(j)])];
    d[static_cast<std::size_t>(cols[static_cast<std::size_t>(c)])] = v / a[c][c];
  }
  return true;
}

// The cruise family by Newton's method on (s, ta, tb) from a guess; false when it does not settle
// (the nested searches below then decide).
bool newton_cruise(const Problem& p, double vc, double& s, double& ta, double& tb, Nodes& x) noexcept;

bool solve_cruise_newton(const Problem& p, double vc, double c1_guess, double& s, double& ta, double& tb,
                         Nodes& x) noexcept {
  const double T = p.T, sign = vc > 0.0 ? 1.0 : -1.0, smax = slope_bound(p);
  const double d1 = vc - p.v0, d2 = p.v0 + p.dv - vc;
  // The guess: triangular ramps (the envelope not binding), for which ta = √(2|d1|/|s|),
  // T − tb = √(2|d2|/|s|) and the position made up is T|d1| − (|d1|·ta + |d2|·(T − tb))/3.
  double mag = std::clamp(std::abs(c1_guess), smax * 1e-6, smax);
  const double w = std::sqrt(2.0) * (std::pow(std::abs(d1), 1.5) + std::pow(std::abs(d2), 1.5)) / 3.0;
  const double root = w > 0.0 ? (T * std::abs(d1) - sign * p.dp) / w : -1.0;  // 1/√|s|
  if (root > 0.0) mag = std::clamp(1.0 / (root * root), smax * 1e-9, smax);
  for (int k = 0; k < 20; ++k, mag = std::min(smax, mag * 4.0)) {
    ta = std::sqrt(2.0 * std::abs(d1) / mag);
    tb = T - std::sqrt(2.0 * std::abs(d2) / mag);
    if (ta <= tb || mag == smax) break;
  }
  s = -sign * mag;
  if (!(ta <= tb)) return false;
  return newton_cruise(p, vc, s, ta, tb, x);
}

// Newton's method on (s, ta, tb) of the cruise family at vc from where they stand (ta <= tb).
bool newton_cruise(const Problem& p, double vc, double& s, double& ta, double& tb, Nodes& x) noexcept {
  const double T = p.T, sign = vc > 0.0 ? 1.0 : -1.0, smax = slope_bound(p);
  const double d1 = vc - p.v0, d2 = p.v0 + p.dv - vc;
  std::array<FreeSums, 2> sums{}, trial{};  // the iterate's, for its Jacobian; a trial's
  const auto residual = [&](double ss, double a, double b, std::array<double, 3>& r,
                            std::array<FreeSums, 2>& free_sums) {
    nodes_of(p.env, cruise(ss, a, b), T, p.a0, p.jerk_limited, x);
    const CruiseMoments c = cruise_moments(x, T, a, b);
    free_sums = {c.free_before, c.free_after};
    r[0] = (c.dv_before - d1) / p.scale_v;
    r[1] = (c.dv_after - d2) / p.scale_v;
    r[2] = (c.dp - p.dp) / p.scale_p;
    return std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  };
  std::array<double, 3> r{};
  double norm = residual(s, ta, tb, r, sums);
  for (int iter = 0; iter < 40; ++iter) {
    if (norm <= 1e-12) return true;
    // The Jacobian (x holds this iterate's nodes), rows scaled as the residuals.
    const double at_a = std::clamp(0.0, p.env.lower(ta), p.env.upper(ta));
    const double at_b = std::clamp(0.0, p.env.lower(tb), p.env.upper(tb));
    const FreeSums &fa = sums[0], &fb = sums[1];
    double m[3][3] = {{fa.t1 - ta * fa.t0, at_a - s * fa.t0, 0.0},
                      {fb.t1 - tb * fb.t0, 0.0, -at_b - s * fb.t0},
                      {-T * ta * fa.t0 + (T + ta) * fa.t1 - fa.t2 - T * tb * fb.t0 + (T + tb) * fb.t1 - fb.t2,
                       -s * (T * fa.t0 - fa.t1), -s * (T * fb.t0 - fb.t1)}};
    for (int j = 0; j < 3; ++j) {
      m[0][j] /= p.scale_v;
      m[1][j] /= p.scale_v;
      m[2][j] /= p.scale_p;
    }
    // m·d = −r. Where the state starts at the cruise velocity (or ends at it) there is no ramp
    // before (after) the cruise: its row is zero and its time stays where it is.
    std::array<double, 3> d{};
    if (!solve_reduced(m, r, d)) return false;
    double step = 1.0;
    bool improved = false;
    for (int k = 0; k < 20; ++k, step *= 0.5) {
      const double ns = -sign * std::clamp(-sign * (s + step * d[0]), smax * 1e-12, smax);
      const double na = std::clamp(ta + step * d[1], 0.0, T), nb = std::clamp(tb + step * d[2], 0.0, T);
      if (na > nb) continue;
      std::array<double, 3> nr{};
      const double nn = residual(ns, na, nb, nr, trial);
      if (nn < norm) {
        sums = trial;
        s = ns;
        ta = na;
        tb = nb;
        r = nr;
        norm = nn;
        improved = true;
        break;
      }
    }
    if (!improved) return false;
    // x holds the accepted iterate's nodes (the last evaluated), for the next Jacobian.
  }
  return norm <= 1e-12;
}

// The cruise family at velocity vc (±V): s from the position, ta and tb from the velocity to make
// up before and after the cruise. False when it does not fit.
bool solve_cruise(const Problem& p, double vc, double& s_out, double& ta, double& tb, Nodes& x) noexcept {
  const double T = p.T, sign = vc > 0.0 ? 1.0 : -1.0, smax = slope_bound(p);
  const double v1 = p.v0 + p.dv;
  // ∫α over [0, ta] with ℓ = s(t − ta): rises with ta (for s of the cruise's sign).
  const auto before = [&](double s, double t) {
    nodes_of(p.env, affine(-s * t, s), T, p.a0, p.jerk_limited, x);
    return moments_of(x, T, 0.0, t).dv - (vc - p.v0);
  };
  const auto after = [&](double s, double t) {
    nodes_of(p.env, affine(-s * t, s), T, p.a0, p.jerk_limited, x);
    return moments_of(x, T, t, T).dv - (v1 - vc);
  };
  const auto times = [&](double s, double& a, double& b) {
    a = (vc == p.v0 && p.a0 == 0.0) ? 0.0 : find_root([&](double t) { return before(s, t); }, 0.0, T, 1e-15 * T).x;
    b = vc == v1 ? T : find_root([&](double t) { return after(s, t); }, 0.0, T, 1e-15 * T).x;
  };
  // The position made up, against the slope's size: more slope, shorter ramps, a longer cruise.
  const auto h = [&](double mag) {
    const double s = -sign * mag;
    double a = 0.0, b = 0.0;
    times(s, a, b);
    if (std::isnan(a) || std::isnan(b)) return -sign * kInf;
    if (a > b) return -sign * p.scale_p * (1.0 + (a - b) / T);  // no room for a cruise
    return evaluate(p, cruise(s, a, b), x).dp - p.dp;
  };
  const double lo = smax * 1e-9, hlo = h(lo), hhi = h(smax);
  if (!(sign * hhi >= -1e-11 * p.scale_p) || !(sign * hlo <= 0.0)) return false;
  const SearchResult r = find_root_from(h, lo, hlo, smax, hhi, 1e-15 * smax, 300);
  if (std::isnan(r.x)) return false;
  s_out = -sign * r.x;
  times(s_out, ta, tb);
  if (!(ta <= tb)) return false;
  // The nested searches settle to about 1e-11 of the position: next to a gap of the feasible
  // durations, where the cruise's slope barely reaches the target, the bracket's last step left
  // 1.0e-11 and the plan flickered between feasible and not over 2e-6 of the duration (the
  // 10^6-state run's case 261243). 1e-10 of the move is still far below any encoder's count.
  return converged(p, evaluate(p, cruise(s_out, ta, tb), x), 1e-10);
}

// The brake phase: appends constant-jerk segments bringing (v, a) inside the limits as fast as
// they allow; returns the time it took.
struct Brake {
  std::array<Segment, 4> seg{};
  std::size_t n = 0;
  double t = 0.0, p = 0.0, v = 0.0, a = 0.0;
  void run(double jerk, double d) noexcept {
    if (!(d > 0.0)) return;
    seg[n++] = {t, d, p, v, a, jerk, 0.0, 0.0};
    p += d * (v + d * (a / 2.0 + d * jerk / 6.0));
    v += d * (a + d * jerk / 2.0);
    a += d * jerk;
    t += d;
  }
  void step_to(double acc) noexcept { a = acc; }  // without a jerk limit
};

void brake_inside(Brake& b, const Limits& lim) noexcept {
  const double J = lim.jerk, A = lim.acceleration, V = lim.velocity;
  const bool jl = lim.has_jerk();
  if (std::abs(b.a) > A) {
    const double to = std::copysign(A, b.a);
    if (jl) {
      b.run(-std::copysign(J, b.a), (std::abs(b.a) - A) / J);
      b.a = to;
    } else {
      b.step_to(to);
    }
  }
  if (!lim.has_velocity()) return;
  // The velocity the acceleration's return to zero leads to at the fastest.
  const double drift = jl ? b.a * std::abs(b.a) / (2.0 * J) : 0.0;
  const double reach = b.v + drift;
  if (std::abs(reach) <= V && std::abs(b.v) <= V) return;
  const double side = reach > V || b.v > V ? 1.0 : -1.0;  // brake toward side·V from above
  const double goal = side * V;
  // Time-optimal change to (goal, 0): jerk −side·J down to −side·ap, hold at −side·A if needed, back up.
  const double a = side * b.a, over = side * (b.v - goal);  // in the braking direction
  if (jl) {
    double ap = std::sqrt(std::max(0.0, (a * a + 2.0 * J * over) / 2.0));
    if (ap < -a) {
      // Already braking harder than the fastest change needs: releasing it ends below the limit.
      b.run(side * J, -a / J);
      b.a = 0.0;
      return;
    }
    double hold = 0.0;
    if (lim.has_acceleration() && ap > A) {
      ap = A;
      hold = ((a * a - 2.0 * A * A) / (2.0 * J) + over) / A;
    }
    b.run(-side * J, (a + ap) / J);
    b.a = -side * ap;
    b.run(0.0, hold);
    b.run(side * J, ap / J);
  } else {
    const double dec = lim.has_acceleration() ? A : kInf;
    b.step_to(-side * dec);
    b.run(0.0, std::isfinite(dec) ? over / dec : 0.0);
  }
  b.a = 0.0;
  b.v = goal;
}

// The plan after the brake: nodes to segments, merging pieces of one jerk.
void append_nodes(const Nodes& x, double v0, double t0, double p0, double jerk_limit,
                  std::array<Segment, kMaxSegments + 4>& out, std::size_t& n) noexcept {
  double v = v0, p = p0;
  // The plan's acceleration scale, for what counts as rounding in it.
  double a_scale = 1e-300;
  for (std::size_t i = 0; i < x.n; ++i) a_scale = std::max(a_scale, std::abs(x.a[i]));
  for (std::size_t i = 0; i + 1 < x.n; ++i) {
    const double d = x.t[i + 1] - x.t[i];
    if (!(d > 0.0)) continue;
    // A piece on an envelope's line has the limit's jerk; over a short piece the nodes' rounding
    // can put it a few 1e-9 beyond (or, over 1e-10 s, 1.5e-6 beyond: the 10^6-state run's case
    // 203049): back on the limit, where that moves its end by no more than rounding.
    double j = (x.a[i + 1] - x.a[i]) / d;
    if (std::abs(j) > jerk_limit &&
        (std::abs(j) <= jerk_limit * (1.0 + 1e-6) || (std::abs(j) - jerk_limit) * d <= 1e-12 * a_scale))
      j = std::copysign(jerk_limit, j);
    const double a = x.a[i];
    Segment* last = n > 0 ? &out[n - 1] : nullptr;
    // Merged when running this piece on the last one's jerk changes its velocity by no more than
    // rounding does (an absolute tolerance on the jerk drifted 5e-9 of V over a 300 s cruise).
    // The acceleration must carry on too: a piece of 1.3e-8 s at another jerk merged within the
    // velocity's rounding left a step of 2.4e-6 rad/s² at its end (a velocity change in the
    // 200 000-state run, case 32148).
    const auto merge_error = [&] {
      const double da = std::abs(last->acceleration + last->jerk * last->duration_s - a);
      return da * d + std::abs(last->jerk - j) * d * d / 2.0;
    };
    const auto merge_step = [&] {
      return std::abs(last->acceleration + last->jerk * last->duration_s - a) + std::abs(last->jerk - j) * d;
    };
    if (last != nullptr &&
        merge_error() <= 1e-14 * std::max({std::abs(v), std::abs(a) * d, std::abs(j) * d * d, 1e-300}) &&
        merge_step() <= 1e-12 * a_scale) {
      last->duration_s += d;
    } else if (n < out.size()) {
      last = &out[n++];
      *last = {t0 + x.t[i], d, p, v, a, j, 0.0, 0.0};
    } else {
      return;
    }
    // The next segment starts where this one ends, exactly.
    const State e = segment_state(*last, last->duration_s);
    p = e.position;
    v = e.velocity;
  }
}

bool finite(double v) noexcept { return std::isfinite(v); }

// The brake's segments and the nodes' as the plan's profile (kNoConvergence if they do not fit).
void finish_plan(const Brake& b, const Nodes& x, double v0, double jerk_limit, FromStatePlan& out) noexcept {
  std::array<Segment, kMaxSegments + 4> segs{};
  std::size_t n = 0;
  for (std::size_t i = 0; i < b.n; ++i) segs[n++] = b.seg[i];
  append_nodes(x, v0, b.t, b.p, jerk_limit, segs, n);
  if (n > kMaxSegments) {
    out.result = FromStateResult::kNoConvergence;
    return;
  }
  out.profile = Profile::from_segments(Kind::kOptimal, std::span<const Segment>(segs.data(), n));
  out.result = FromStateResult::kOk;
}

// Valid input, then the brake phase bringing the state inside the limits: false for bad input
// (out.result stays kBadInput) or for no time left after the brake to take the acceleration
// back to zero (kInfeasible).
bool brake_first(const MotionState& start, double v1, double duration_s, const Limits& L, Brake& b, double& rest,
                 FromStatePlan& out) noexcept {
  if (!finite(start.velocity) || !finite(start.acceleration) || !finite(v1) || !(duration_s > 0.0) ||
      !finite(duration_s) || !(L.velocity > 0.0) || !(L.acceleration > 0.0) || !(L.jerk > 0.0) ||
      std::abs(v1) > L.velocity) {
    return false;
  }
  b.v = start.velocity;
  b.a = start.acceleration;
  brake_inside(b, L);
  out.brake_s = b.t;
  rest = duration_s - b.t;
  if (!(rest > 0.0) || (L.has_jerk() && std::abs(b.a) > L.jerk * rest)) {
    out.result = FromStateResult::kInfeasible;
    return false;
  }
  return true;
}

// Beyond this constant the clipped multiplier is the envelope itself.
double velocity_change_bound(const Problem& p) noexcept {
  return (p.lim.has_acceleration() ? p.lim.acceleration : std::abs(p.dv) / p.T * 4.0) + std::abs(p.a0) + 1.0;
}

// Whether a velocity change fits in T: the envelope's integrals bracket it (after the brake).
bool velocity_change_fits(const MotionState& start, double v1, double T, const Limits& L) noexcept {
  Brake b;
  double rest = 0.0;
  FromStatePlan unused;
  if (!brake_first(start, v1, T, L, b, rest, unused)) return false;
  const Problem p = problem_of(b.v, b.a, 0.0, v1, rest, L);
  Nodes x;
  const double amax = velocity_change_bound(p);
  const double tol = 1e-12 * std::max({std::abs(p.dv), std::abs(b.v), 1e-9});
  return evaluate(p, affine(-amax, 0.0), x).dv <= p.dv + tol && evaluate(p, affine(amax, 0.0), x).dv >= p.dv - tol;
}

}  // namespace

const char* to_string(FromStateResult r) noexcept {
  switch (r) {
    case FromStateResult::kOk: return "ok";
    case FromStateResult::kBadInput: return "bad input";
    case FromStateResult::kInfeasible: return "infeasible";
    case FromStateResult::kNoConvergence: return "no convergence";
  }
  return "?";
}

FromStatePlan plan_from_state(const MotionState& start, const Target& target, double duration_s,
                              const Limits& limits) noexcept {
  FromStatePlan out;
  const Limits& L = limits;
  Brake b;
  double T = 0.0;
  if (!finite(target.position) || !brake_first(start, target.velocity, duration_s, L, b, T, out)) return out;
  const Problem p = problem_of(b.v, b.a, target.position - b.p, target.velocity, T, L);
  Nodes x;
  double c0 = 0.0, c1 = 0.0;
  bool ok = false;
  const double vtol = 1e-9 * (L.has_velocity() ? L.velocity : 1.0);
  // Where the line itself (no envelope) peaks well beyond the velocity limit the plan cruises:
  // the cruise family is tried first. A solution of it within the limits is the optimum (the
  // problem is convex and its multiplier has the cruise's sign), so the affine family's
  // solve is skipped; otherwise the plan goes the usual way.
  if (L.has_velocity() && (L.has_jerk() || L.has_acceleration())) {
    const double u1 = (p.dv * T / 2.0 - p.dp) * 12.0 / (T * T * T), u0 = p.dv / T - u1 * T / 2.0;
    const double t_peak = u1 != 0.0 ? -u0 / u1 : -1.0;
    const double v_peak = t_peak > 0.0 && t_peak < T ? p.v0 - u0 * u0 / (2.0 * u1) : p.v0;
    if (std::abs(v_peak) > 1.1 * L.velocity) {
      const double vc = std::copysign(L.velocity, v_peak);
      double s = 0.0, ta = 0.0, tb = 0.0;
      if (solve_cruise_newton(p, vc, u1, s, ta, tb, x) && peak_speed(x, p.v0) <= L.velocity + vtol) {
        out.velocity_binds = true;
        finish_plan(b, x, p.v0, L.jerk, out);
        return out;
      }
    }
  }
  if (!L.has_jerk() && !L.has_acceleration()) {
    // No envelope: α is the line itself.
    c1 = (p.dv * T / 2.0 - p.dp) * 12.0 / (T * T * T);
    c0 = p.dv / T - c1 * T / 2.0;
    evaluate(p, affine(c0, c1), x);
    ok = true;
  } else {
    // Either solve leaves the nodes of its solution in x.
    ok = solve_affine(p, c0, c1, x) || solve_affine_nested(p, c0, c1, x);
  }
  if (L.has_velocity() && (!ok || peak_speed(x, p.v0) > L.velocity + vtol)) {
    // Cruise at the limit on the side the affine plan crossed (or toward the target).
    double vmin = 0.0, vmax = 0.0;
    velocity_range(x, p.v0, vmin, vmax);
    const double vc = ok ? (vmax > L.velocity ? L.velocity : -L.velocity) : (p.dp >= 0.0 ? L.velocity : -L.velocity);
    double s = 0.0, ta = 0.0, tb = 0.0;
    bool found = solve_cruise_newton(p, vc, c1, s, ta, tb, x);
    if (!found && ok && c1 != 0.0) {
      // From the affine plan itself: its multiplier is the cruise family's with a cruise of no
      // length at its zero. Where the limit is only just crossed (the cruise is short) the
      // triangular guess can close the cruise up; this start opens it.
      const double t0 = -c0 / c1;
      if (t0 > 0.0 && t0 < T && (vc > 0.0 ? -c1 : c1) > 0.0) {
        s = c1;
        ta = tb = t0;
        found = newton_cruise(p, vc, s, ta, tb, x);
      }
    }
    // Newton leaves the plan's nodes in x; the nested searches do not.
    if (!found && solve_cruise(p, vc, s, ta, tb, x)) {
      evaluate(p, cruise(s, ta, tb), x);
      found = true;
    }
    if (found) {
      out.velocity_binds = true;
      ok = peak_speed(x, p.v0) <= L.velocity + vtol;
      if (!ok) {
        out.result = FromStateResult::kNoConvergence;
        return out;
      }
    } else {
      out.result = FromStateResult::kInfeasible;
      return out;
    }
  }
  if (!ok) {
    out.result = FromStateResult::kInfeasible;
    return out;
  }
  finish_plan(b, x, p.v0, L.jerk, out);
  return out;
}

FromStatePlan plan_velocity_change(const MotionState& start, double v1, double duration_s,
                                   const Limits& limits) noexcept {
  FromStatePlan out;
  const Limits& L = limits;
  Brake b;
  double T = 0.0;
  if (!brake_first(start, v1, duration_s, L, b, T, out)) return out;
  // The position is free: only ∫α = v1 − v0 is made up (dp is not used).
  const Problem p = problem_of(b.v, b.a, 0.0, v1, T, L);
  Nodes x;
  // ∫α rises with the constant; its reachable range is the envelope's own, [∫L, ∫U].
  const double amax = velocity_change_bound(p);
  const auto f = [&](double c) { return evaluate(p, affine(c, 0.0), x).dv - p.dv; };
  const double f_lo = f(-amax), f_hi = f(amax);
  const double tol = 1e-12 * std::max({std::abs(p.dv), std::abs(b.v), 1e-9});
  if (f_lo > tol || f_hi < -tol) {
    out.result = FromStateResult::kInfeasible;
    return out;
  }
  const double c = f_lo >= 0.0   ? -amax
                   : f_hi <= 0.0 ? amax
                                 : find_root_from(f, -amax, f_lo, amax, f_hi, 1e-14 * amax, 100).x;
  evaluate(p, affine(c, 0.0), x);
  if (L.has_velocity() && peak_speed(x, p.v0) > L.velocity * (1.0 + 1e-9)) {
    out.result = FromStateResult::kInfeasible;
    return out;
  }
  finish_plan(b, x, p.v0, L.jerk, out);
  return out;
}

double velocity_change_duration(const MotionState& start, double v1, double acceleration,
                                const Limits& limits) noexcept {
  const double a = std::min(acceleration > 0.0 ? acceleration : limits.acceleration, limits.acceleration);
  if (!(a > 0.0) || !finite(v1) || !finite(start.velocity)) return std::numeric_limits<double>::quiet_NaN();
  double T = std::abs(v1 - start.velocity) / a + (limits.has_jerk() ? a / limits.jerk : 0.0);
  T = std::max(T, 1e-6);
  // The envelope widens with T, so feasibility is monotone in it: the pace's duration when it
  // fits, else (an acceleration to take back first, a brake phase) the least that fits, by
  // doubling and bisection on the envelope's integrals alone (two evaluations each).
  const auto fits = [&](double t) { return velocity_change_fits(start, v1, t, limits); };
  if (fits(T)) return T;
  double lo = T, hi = 2.0 * T;
  for (int k = 0; k < 60 && !fits(hi); ++k) {
    lo = hi;
    hi *= 2.0;
  }
  if (!fits(hi)) return std::numeric_limits<double>::infinity();
  for (int k = 0; k < 60 && hi - lo > 1e-9 * hi; ++k) {
    const double mid = 0.5 * (lo + hi);
    (fits(mid) ? hi : lo) = mid;
  }
  return hi;
}

double shortest_from_state(const MotionState& start, const Target& target, const Limits& limits, double from_s,
                           double horizon_s) noexcept {
  const auto feasible = [&](double T) {
    return plan_from_state(start, target, T, limits).result == FromStateResult::kOk;
  };
  if (plan_from_state(start, target, horizon_s, limits).result == FromStateResult::kBadInput) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  // The first feasible duration on a geometric scan (steps of 2 %, finer than any gap's ends move
  // apart), then bisection below it.
  // No move is shorter than the distance at the velocity limit or the velocity change at the
  // acceleration limit take.
  double bound = 1e-6;
  if (limits.has_velocity()) bound = std::max(bound, std::abs(target.position) / limits.velocity);
  if (limits.has_acceleration())
    bound = std::max(bound, std::abs(target.velocity - start.velocity) / limits.acceleration);
  double lo = std::max(0.0, from_s), hi = std::max(bound, from_s);
  if (from_s > 0.0 && feasible(from_s)) return from_s;
  while (hi <= horizon_s && !feasible(hi)) {
    lo = hi;
    hi *= 1.02;
  }
  if (hi > horizon_s) return kInf;
  for (std::size_t i = 0; i < 200 && hi - lo > 1e-10 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (feasible(mid) ? hi : lo) = mid;
  }
  return hi;
}

}  // namespace joule::profiles
