// SPDX-License-Identifier: Apache-2.0
#pragma once
// The battery objective's own shape (private to joule::profiles): where braking gives back less
// than it took, the least battery energy over every profile whose acceleration is piecewise
// linear on equal segments, refined from a plan of the families. Newton's method on the knot
// accelerations with the move's end (at rest, at θ) as its two linear constraints; the max in
// the objective smoothed and taken down to its limit in bounded stages. No recursion; at most
// kStages × kSteps Newton steps.

#include <optional>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/kind.hpp"
#include "joule/profiles/profile.hpp"

namespace joule::profiles::detail {

// Segments of the refined shape (kMaxSegments at most).
inline constexpr int kBatterySegments = 20;

// A profile of kBatterySegments constant-jerk segments from rest to rest over `start`'s θ and T
// with less battery energy than `start` and within `limits`; nullopt when none was found.
std::optional<Profile> refine_battery_shape(const Profile& start, const Motor& motor, const Limits& limits) noexcept;

}  // namespace joule::profiles::detail
