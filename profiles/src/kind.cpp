// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/kind.hpp"

#include <cstdio>

namespace joule::profiles {

std::string format_number(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.6g", v);
  return buffer;
}

namespace {

std::string number(double v) { return format_number(v); }

bool finite(const Timing& t) { return std::isfinite(t.x1) && std::isfinite(t.x2) && std::isfinite(t.r2); }

}  // namespace

std::string_view to_string(Kind kind) noexcept {
  switch (kind) {
    case Kind::kParabolic: return "parabolic";
    case Kind::kTrapezoid: return "trapezoid";
    case Kind::kQuadraticSpline: return "quadratic-spline";
    case Kind::kSCurve: return "s-curve";
    case Kind::kAsCurve: return "as-curve";
    case Kind::kOptimal: return "optimal";
  }
  return "unknown";
}

std::optional<Kind> parse_kind(std::string_view name) noexcept {
  for (Kind k : kAllKinds) {
    if (to_string(k) == name) return k;
  }
  return std::nullopt;
}

std::string validate(Kind kind, const Timing& t) {
  // The kind's name only for a message: a valid timing allocates nothing.
  auto k = [kind] { return std::string(to_string(kind)); };
  if (!finite(t)) return k() + ": timing parameters must be finite numbers";
  switch (kind) {
    case Kind::kParabolic:
    case Kind::kOptimal: return {};
    case Kind::kTrapezoid:
      if (!(t.x1 > 0.0 && t.x1 <= 0.5)) return k() + ": x1 = " + number(t.x1) + " is outside 0 < x1 <= 1/2";
      return {};
    case Kind::kQuadraticSpline:
      if (!(t.x1 > 0.0 && t.x1 <= 0.25)) return k() + ": x1 = " + number(t.x1) + " is outside 0 < x1 <= 1/4";
      return {};
    case Kind::kSCurve:
    case Kind::kAsCurve:
      if (!(t.x1 > 0.0)) return k() + ": x1 = " + number(t.x1) + " must be > 0";
      if (!(t.x1 <= t.x2)) {
        return k() + ": x1 = " + number(t.x1) + " must not exceed x2 = " + number(t.x2) + " (0 < x1 <= x2)";
      }
      if (kind == Kind::kSCurve) {
        if (!(t.x1 + t.x2 <= 0.5)) {
          return k() + ": x1 + x2 = " + number(t.x1 + t.x2) + " is outside x1 + x2 <= 1/2";
        }
        return {};
      }
      if (!(t.r2 > 0.0)) return k() + ": r2 = " + number(t.r2) + " must be > 0";
      if (!((t.x1 + t.x2) * (1.0 + t.r2) <= 1.0)) {
        return k() + ": (x1 + x2)(1 + r2) = " + number((t.x1 + t.x2) * (1.0 + t.r2)) +
               " is outside (x1 + x2)(1 + r2) <= 1 (the cruise would be negative)";
      }
      return {};
  }
  return "unknown profile kind";
}

Timing paper_timing(Kind kind) noexcept {
  switch (kind) {
    case Kind::kTrapezoid: return {1.0 / 3.0, 0.0, 1.0};
    case Kind::kQuadraticSpline: return {1.0 / 6.0, 0.0, 1.0};
    case Kind::kSCurve: return {0.01, 0.32, 1.0};
    case Kind::kAsCurve: return {0.01, 0.35, 0.98};
    case Kind::kParabolic:
    case Kind::kOptimal: break;
  }
  return {};
}

}  // namespace joule::profiles
