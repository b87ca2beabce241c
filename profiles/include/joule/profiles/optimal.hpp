// SPDX-License-Identifier: Apache-2.0
#pragma once
// The energy optimum (minimum ∫α² dt) of a rest-to-rest move of fixed duration under any subset
// of velocity, acceleration and jerk limits.
//
// Method (exact arc structure). The problem is convex and symmetric in time, so the optimum is
// antisymmetric in acceleration. Its Lagrangian makes α the L2 projection of an affine function
// onto the limits, which gives the acceleration phase
//     α(t) = min(J·t, A, c·(t0 − t)),  0 <= t <= t0,
// (bang at +J, hold at A, a singular arc of constant jerk −c <= J), a cruise at the velocity limit
// from t0 to T − t0 when it binds (t0 = T/2 when not), and the mirrored deceleration. With one
// limit this reduces to the closed forms of the notes (jerk: bang–singular–bang, acceleration:
// clipped line, velocity: parabolic arcs and cruise); with several, c and t0 come from two nested
// bracketed root searches (v(t0) = V, p(T) = θ) converged to 1e-13.

#include <array>
#include <cstddef>

#include "joule/profiles/profile.hpp"

namespace joule::profiles {

struct OptimalShape {
  bool feasible = false;
  std::array<Piece, kMaxSegments> pieces{};
  std::size_t count = 0;
  // x1 = jerk-limited rise time, x2 = t0 (end of the acceleration phase), as fractions of T.
  Timing timing{};
  double c = 0.0;  // slope of the singular arc (normalised jerk)
};

// In normalised limits: vn = V T/θ, an = A T²/θ, jn = J T³/θ (infinity for none).
// `closed_forms` = false forces the general search even where a closed form exists (for tests).
OptimalShape solve_optimal_shape(double vn, double an, double jn, bool closed_forms = true) noexcept;

// With viscous friction: the minimum of ∫α² + κ²∫ω² (the copper loss of J·α + b·ω at κ = bT/J)
// under the same limits. The singular arc becomes α'' = κ²α (without limits the cosh shape
// ω ∝ 1 − cosh(κ(t − 1/2))/cosh(κ/2)); κ = 0 is the frictionless optimum above. κ is capped at
// kMaxRate (the arcs' boundary layers are then 1/1000 of the move). The acceleration phase is a
// rise at +J, a hold at A, a bang at −J (and, with strong friction, back at +J), the arc and the
// cruise (optimal.cpp derives each junction). Not feasible where that structure does not fit the
// limits (mostly just above the time optimum); the caller falls back to the frictionless shape.
inline constexpr double kMaxRate = 1000.0;
OptimalShape solve_friction_optimal_shape(double vn, double an, double jn, double kappa) noexcept;

// The shortest duration of any rest-to-rest move of |θ| under the limits (the classic
// 7-segment time optimum). With only a velocity limit it is an infimum (θ/V), never reached.
double time_optimal_duration(double theta_rad, const Limits& limits) noexcept;

// That time-optimal move as a normalised shape (θ = T = 1 at its own duration): it meets the
// limits at every T >= time_optimal_duration. Not feasible where the optimum is only an infimum
// (no acceleration or jerk limit).
OptimalShape time_optimal_shape(double theta_rad, const Limits& limits) noexcept;

}  // namespace joule::profiles
