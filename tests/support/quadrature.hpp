// SPDX-License-Identifier: Apache-2.0
#pragma once
// Adaptive Simpson quadrature: an integrator that knows nothing of the profiles' structure, so
// the closed forms can be checked against it. It refines around steps and kinks by itself.

#include <cmath>

namespace joule::testing {

namespace detail {
template <typename F>
double simpson_step(F& f, double a, double b, double fa, double fm, double fb, double whole, double tol, int depth) {
  const double m = (a + b) / 2, lm = (a + m) / 2, rm = (m + b) / 2;
  const double flm = f(lm), frm = f(rm);
  const double left = (m - a) / 6 * (fa + 4 * flm + fm);
  const double right = (b - m) / 6 * (fm + 4 * frm + fb);
  const double delta = left + right - whole;
  // Below double precision no refinement helps: stop where the panel can no longer be halved.
  if (depth <= 0 || std::abs(delta) <= 15 * tol || b - a <= 1e-14 * (std::abs(a) + std::abs(b))) {
    return left + right + delta / 15;
  }
  return simpson_step(f, a, m, fa, flm, fm, left, tol / 2, depth - 1) +
         simpson_step(f, m, b, fm, frm, fb, right, tol / 2, depth - 1);
}
}  // namespace detail

template <typename F>
double integrate(F&& f, double a, double b, double tol = 1e-12, int max_depth = 48) {
  // Start from 1024 panels so that no feature hides between the first samples.
  double sum = 0.0;
  constexpr int kPanels = 1024;
  for (int i = 0; i < kPanels; ++i) {
    const double lo = a + (b - a) * i / kPanels, hi = a + (b - a) * (i + 1) / kPanels, mid = (lo + hi) / 2;
    const double flo = f(lo), fm = f(mid), fhi = f(hi);
    sum +=
        detail::simpson_step(f, lo, hi, flo, fm, fhi, (hi - lo) / 6 * (flo + 4 * fm + fhi), tol / kPanels, max_depth);
  }
  return sum;
}

}  // namespace joule::testing
