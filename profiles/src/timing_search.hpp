// SPDX-License-Identifier: Apache-2.0
#pragma once
// The feasible timings of the paper's kinds under normalised limits (θ = T = 1), and the
// energy-optimal one among them. Private to joule::profiles.
//
// Each kind's constraints are written in closed form over its free parameter, so the feasible set
// is an interval found in closed form (for the S- and AS-curve at each r2; the AS-curve's r2
// range is bisected); nothing is sampled.

#include <limits>

#include "joule/profiles/kind.hpp"

namespace joule::profiles::detail {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

// Limits in normalised units: v·T/θ, a·T²/θ, j·T³/θ (infinity for none).
struct NormLimits {
  double v = kInf, a = kInf, j = kInf;
};

// A timing's cost where it is not the quadratic copper loss (the battery objective): what the
// move at that timing costs, from its profile.
class TimingCost {
 public:
  virtual ~TimingCost() = default;
  virtual double of(Kind kind, const Timing& t) const noexcept = 0;
};

// Weights of ∫α² and ∫ω² in the normalised objective (the motor's J²/T³ and b²/T), or a cost.
struct Weights {
  double acc = 1.0, vel = 0.0;
  const TimingCost* cost = nullptr;  // when set, it alone is the objective
  bool acceleration_only() const noexcept { return vel == 0.0 && cost == nullptr; }
};

struct TimingResult {
  bool feasible = false;
  Timing timing{};
};

// The energy-optimal timing of a paper kind (not `optimal`) under the limits.
TimingResult best_timing(Kind kind, const NormLimits& lim, const Weights& w) noexcept;

// Whether any timing of the kind meets the limits (cheaper than best_timing).
bool any_timing(Kind kind, const NormLimits& lim) noexcept;

// Largest ratio of a peak to its limit (and of the structural bounds to 1) of a paper kind at an
// explicit timing: <= 1 when the timing is feasible.
double worst_ratio(Kind kind, const Timing& t, const NormLimits& lim) noexcept;

// Normalised peaks of a paper kind at a timing, in closed form.
struct Peaks {
  double v = 0.0, a = 0.0, j = 0.0;
};
Peaks peaks(Kind kind, const Timing& t) noexcept;

}  // namespace joule::profiles::detail
