// SPDX-License-Identifier: Apache-2.0
#pragma once
// Bracketed one-dimensional search: Brent's minimiser and root finder. The profile optimiser
// composes these; nothing in joule searches a grid.

#include <cmath>
#include <limits>
#include <utility>

namespace joule::profiles {

struct SearchResult {
  double x = std::numeric_limits<double>::quiet_NaN();
  double value = std::numeric_limits<double>::quiet_NaN();
  int evaluations = 0;
};

// The minimum of f on [a, b] (f unimodal there), to |Δx| <= tol + 4·eps·|x|. Boundary minima are
// found too: both ends are evaluated.
template <typename F>
SearchResult minimize_bracketed(F&& f, double a, double b, double tol = 1e-10, int max_iter = 200) {
  constexpr double kGolden = 0.3819660112501051;
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  SearchResult r;
  if (!(b > a)) {
    r.x = a;
    r.value = f(a);
    r.evaluations = 1;
    return r;
  }
  double x = a + kGolden * (b - a), w = x, v = x;
  double fx = f(x), fw = fx, fv = fx;
  double d = 0.0, e = 0.0;
  int n = 1;
  const double lo0 = a, hi0 = b;
  for (int iter = 0; iter < max_iter; ++iter) {
    const double m = 0.5 * (a + b);
    const double tol1 = tol + 4.0 * kEps * std::abs(x);
    const double tol2 = 2.0 * tol1;
    if (std::abs(x - m) <= tol2 - 0.5 * (b - a)) break;
    bool golden = true;
    if (std::abs(e) > tol1) {
      double rr = (x - w) * (fx - fv);
      double q = (x - v) * (fx - fw);
      double p = (x - v) * q - (x - w) * rr;
      q = 2.0 * (q - rr);
      if (q > 0.0) p = -p;
      q = std::abs(q);
      const double e_old = e;
      e = d;
      if (std::abs(p) < std::abs(0.5 * q * e_old) && p > q * (a - x) && p < q * (b - x)) {
        d = p / q;
        const double u = x + d;
        if (u - a < tol2 || b - u < tol2) d = x < m ? tol1 : -tol1;
        golden = false;
      }
    }
    if (golden) {
      e = (x < m ? b : a) - x;
      d = kGolden * e;
    }
    const double u = std::abs(d) >= tol1 ? x + d : x + (d > 0.0 ? tol1 : -tol1);
    const double fu = f(u);
    ++n;
    if (fu <= fx) {
      (u < x ? b : a) = x;
      v = w, fv = fw;
      w = x, fw = fx;
      x = u, fx = fu;
    } else {
      (u < x ? a : b) = u;
      if (fu <= fw || w == x) {
        v = w, fv = fw;
        w = u, fw = fu;
      } else if (fu <= fv || v == x || v == w) {
        v = u, fv = fu;
      }
    }
  }
  // Brent never evaluates the ends; a minimum on the boundary must be caught there.
  for (double end : {lo0, hi0}) {
    const double fe = f(end);
    ++n;
    if (fe < fx) x = end, fx = fe;
  }
  r.x = x;
  r.value = fx;
  r.evaluations = n;
  return r;
}

// A root of f in [a, b] where f(a) and f(b) differ in sign (or one is zero), to |Δx| <= tol.
// Returns NaN in x when the bracket does not hold a sign change.
template <typename F>
SearchResult find_root(F&& f, double a, double b, double tol = 1e-13, int max_iter = 200);

// The same, with f(a) and f(b) already known.
template <typename F>
SearchResult find_root_from(F&& f, double a, double fa, double b, double fb, double tol = 1e-13, int max_iter = 200) {
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  SearchResult r;
  int n = 0;
  if (fa == 0.0) return {a, 0.0, n};
  if (fb == 0.0) return {b, 0.0, n};
  if ((fa > 0.0) == (fb > 0.0) || std::isnan(fa) || std::isnan(fb)) {
    r.evaluations = n;
    return r;
  }
  double c = a, fc = fa, d = b - a, e = d;
  for (int iter = 0; iter < max_iter; ++iter) {
    if ((fb > 0.0) == (fc > 0.0)) {
      c = a, fc = fa;
      d = e = b - a;
    }
    if (std::abs(fc) < std::abs(fb)) {
      a = b, b = c, c = a;
      fa = fb, fb = fc, fc = fa;
    }
    const double tol1 = 2.0 * kEps * std::abs(b) + 0.5 * tol;
    const double m = 0.5 * (c - b);
    if (std::abs(m) <= tol1 || fb == 0.0) break;
    if (std::abs(e) >= tol1 && std::abs(fa) > std::abs(fb)) {
      double p, q;
      const double s = fb / fa;
      if (a == c) {
        p = 2.0 * m * s;
        q = 1.0 - s;
      } else {
        const double qq = fa / fc, rr = fb / fc;
        p = s * (2.0 * m * qq * (qq - rr) - (b - a) * (rr - 1.0));
        q = (qq - 1.0) * (rr - 1.0) * (s - 1.0);
      }
      if (p > 0.0) q = -q;
      p = std::abs(p);
      if (2.0 * p < std::min(3.0 * m * q - std::abs(tol1 * q), std::abs(e * q))) {
        e = d;
        d = p / q;
      } else {
        d = m;
        e = m;
      }
    } else {
      d = m;
      e = m;
    }
    a = b, fa = fb;
    b += std::abs(d) > tol1 ? d : (m > 0.0 ? tol1 : -tol1);
    fb = f(b);
    ++n;
  }
  r.x = b;
  r.value = fb;
  r.evaluations = n;
  return r;
}

template <typename F>
SearchResult find_root(F&& f, double a, double b, double tol, int max_iter) {
  const double fa = f(a), fb = f(b);
  SearchResult r = find_root_from(f, a, fa, b, fb, tol, max_iter);
  r.evaluations += 2;
  return r;
}

}  // namespace joule::profiles
