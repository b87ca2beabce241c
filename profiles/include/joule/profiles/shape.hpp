// SPDX-License-Identifier: Apache-2.0
#pragma once
// Measures of a normalised shape (θ = T = 1). A move of θ in T scales them: ∫α² = M θ²/T³,
// ∫ω² = W θ²/T, peaks v·θ/T, a·θ/T², j·θ/T³.

#include <span>

#include "joule/profiles/profile.hpp"

namespace joule::profiles {

struct ShapeMetrics {
  double m = 0.0;  // ∫α² dt
  double w = 0.0;  // ∫ω² dt
  double peak_velocity = 0.0;
  double peak_acceleration = 0.0;
  double peak_jerk = 0.0;     // infinite where the acceleration steps
  double end_position = 0.0;  // 1 for a valid shape
  double end_velocity = 0.0;  // 0 for a valid shape
};

ShapeMetrics measure_shape(std::span<const Piece> shape) noexcept;

// Appends the mirror image of an acceleration phase (α_dec(t) = −α_acc(T − t)) after `count`
// pieces of `out`; returns the new count.
std::size_t append_mirror(std::span<const Piece> accel, std::array<Piece, kMaxSegments>& out,
                          std::size_t count) noexcept;

}  // namespace joule::profiles
