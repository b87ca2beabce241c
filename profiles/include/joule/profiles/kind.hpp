// SPDX-License-Identifier: Apache-2.0
#pragma once
// The acc/dec profile kinds and their time parameters, as the paper names them. Times are
// fractions of the move duration T ("x = t/T").

#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

namespace joule::profiles {

enum class Kind { kParabolic, kTrapezoid, kQuadraticSpline, kSCurve, kAsCurve, kOptimal };

inline constexpr std::array kAllKinds{Kind::kParabolic, Kind::kTrapezoid, Kind::kQuadraticSpline,
                                      Kind::kSCurve,    Kind::kAsCurve,   Kind::kOptimal};

// "parabolic", "trapezoid", "quadratic-spline", "s-curve", "as-curve", "optimal".
std::string_view to_string(Kind kind) noexcept;
std::optional<Kind> parse_kind(std::string_view name) noexcept;

// x1, x2: fractions of T; r2: deceleration segments over acceleration segments (AS-curve).
// Kinds use what they need: trapezoid and quadratic spline x1; S-curve x1, x2; AS-curve all three.
struct Timing {
  double x1 = 0.0;
  double x2 = 0.0;
  double r2 = 1.0;
  friend bool operator==(const Timing&, const Timing&) = default;
};

// Limits of the axis, in its own units (rad, rad/s, rad/s², rad/s³); infinity means none.
struct Limits {
  static constexpr double kNone = std::numeric_limits<double>::infinity();
  double velocity = kNone;
  double acceleration = kNone;
  double jerk = kNone;

  bool has_velocity() const noexcept { return std::isfinite(velocity); }
  bool has_acceleration() const noexcept { return std::isfinite(acceleration); }
  bool has_jerk() const noexcept { return std::isfinite(jerk); }
};

// Empty when `timing` is valid for `kind`, else a message naming the parameter and its range,
// e.g. "trapezoid: x1 = 0.6 is outside 0 < x1 <= 1/2".
std::string validate(Kind kind, const Timing& timing);

// A number as error messages print it (%.6g).
std::string format_number(double value);

// The timing the paper publishes as optimal for each kind (Table 2, first row).
Timing paper_timing(Kind kind) noexcept;

}  // namespace joule::profiles
