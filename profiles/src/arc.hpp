// SPDX-License-Identifier: Apache-2.0
#pragma once
// A singular arc of the energy optimum with viscous friction: the acceleration obeys α'' = k²α
// on [0, d] (k = b/J, or its normalised κ = kT), from α(0) = a0 to α(d) = a1; with k = 0 it is
// the constant-jerk line of the frictionless optimum. Evaluation is stable for every k·d: below
// 0.5 from the start state with series where sinh and cosh cancel, above it as the two decaying
// exponentials e^(−kτ) and e^(−k(d−τ)), whose coefficients stay the size of α/k.

namespace joule::profiles::detail {

struct ArcState {
  double position = 0.0;  // from the arc's start
  double velocity = 0.0;
  double acceleration = 0.0;
  double jerk = 0.0;
};

class Arc {
 public:
  Arc(double k, double d, double v0, double a0, double a1) noexcept;

  ArcState at(double tau) const noexcept;
  // ∫α² and ∫ω² over the arc, exact to rounding.
  double acceleration_squared() const noexcept;
  double velocity_squared() const noexcept;

 private:
  double k_, d_, v0_, a0_;
  bool two_sided_;
  // Two-sided: ω = w_inf + P e^(−kτ) + Q e^(−k(d−τ)). Forward: the jerk at τ = 0.
  double p_ = 0.0, q_ = 0.0, w_inf_ = 0.0, e_ = 0.0;
  double j0_ = 0.0;
};

}  // namespace joule::profiles::detail
