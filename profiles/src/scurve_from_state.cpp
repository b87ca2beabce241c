// SPDX-License-Identifier: Apache-2.0
// The s-curve from any state (from_state.hpp): two jerk-limited velocity changes around a cruise,
// the cruise velocity found by bracketing and bisection. Closed forms for each phase; bounded
// loops; nothing allocates or throws.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "joule/profiles/from_state.hpp"

namespace joule::profiles {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A jerk-limited change from (v0, a0) to (vc, 0): the acceleration ramped at J towards vc, held
// at A where it reaches it, ramped back to 0. Up to three constant-jerk phases.
struct Change {
  std::array<Segment, 3> phase{};
  double duration = 0.0, distance = 0.0;
};

Change change(double v0, double a0, double vc, double J, double A) noexcept {
  Change c;
  const double v_stop = v0 + a0 * std::abs(a0) / (2.0 * J);
  const double s = vc >= v_stop ? 1.0 : -1.0;
  const double u0 = s * a0, D = s * (vc - v0);
  double up = std::sqrt(std::max(0.0, (2.0 * J * D + u0 * u0) / 2.0)), hold = 0.0;
  if (up > A) {
    up = A;
    hold = std::max(0.0, (D - (2.0 * A * A - u0 * u0) / (2.0 * J)) / A);
  }
  up = std::max(up, std::max(u0, 0.0));
  const std::array<std::pair<double, double>, 3> jd{{{s * J, (up - u0) / J}, {0.0, hold}, {-s * J, up / J}}};
  double p = 0.0, v = v0, a = a0;
  for (std::size_t i = 0; i < 3; ++i) {
    const auto [j, d] = jd[i];
    Segment& seg = c.phase[i];
    seg.duration_s = d;
    seg.position = p;
    seg.velocity = v;
    seg.acceleration = a;
    seg.jerk = j;
    p += v * d + a * d * d / 2.0 + j * d * d * d / 6.0;
    v += a * d + j * d * d / 2.0;
    a += j * d;
    c.duration += d;
  }
  c.distance = p;
  return c;
}

struct Candidate {
  Change first, last;
  double cruise_s = 0.0;
  double error = kNaN;  // end position minus the target; NaN when the changes alone outlast T
};

Candidate candidate(const MotionState& s0, const Target& t, double T, double vc, const Limits& L) noexcept {
  Candidate c;
  c.first = change(s0.velocity, s0.acceleration, vc, L.jerk, L.acceleration);
  c.last = change(vc, 0.0, t.velocity, L.jerk, L.acceleration);
  c.cruise_s = T - c.first.duration - c.last.duration;
  if (c.cruise_s < -1e-12 * T) return c;
  c.cruise_s = std::max(c.cruise_s, 0.0);
  c.error = c.first.distance + vc * c.cruise_s + c.last.distance - t.position;
  return c;
}

Profile build(const Candidate& c, double vc) noexcept {
  std::array<Segment, 7> segs{};
  std::size_t n = 0;
  double p = 0.0;
  for (const Segment& s : c.first.phase) {
    segs[n] = s;
    segs[n++].position += p;
  }
  p += c.first.distance;
  segs[n++] = Segment{0.0, c.cruise_s, p, vc, 0.0, 0.0, 0.0, 0.0};
  p += vc * c.cruise_s;
  for (const Segment& s : c.last.phase) {
    segs[n] = s;
    segs[n++].position += p;
  }
  return Profile::from_segments(Kind::kSCurve, segs);
}

}  // namespace

FromStatePlan plan_scurve_from_state(const MotionState& start, const Target& target, double duration_s,
                                     const Limits& L) noexcept {
  FromStatePlan out;
  const double T = duration_s;
  if (!(std::isfinite(start.velocity) && std::isfinite(start.acceleration) && std::isfinite(target.position) &&
        std::isfinite(target.velocity) && std::isfinite(T) && T > 0.0 && L.has_velocity() && L.has_acceleration() &&
        L.has_jerk() && L.velocity > 0.0 && L.acceleration > 0.0 && L.jerk > 0.0) ||
      std::abs(target.velocity) > L.velocity || std::abs(start.velocity) > L.velocity ||
      std::abs(start.acceleration) > L.acceleration) {
    return out;  // kBadInput
  }
  out.result = FromStateResult::kInfeasible;
  const double V = L.velocity;
  // The changes' total time is smallest at some cruise velocity (golden section) and grows on
  // either side of it: the cruise velocities that leave a cruise >= 0 are one interval around it.
  auto slack = [&](double vc) {
    return T - change(start.velocity, start.acceleration, vc, L.jerk, L.acceleration).duration -
           change(vc, 0.0, target.velocity, L.jerk, L.acceleration).duration;
  };
  const double g = (std::sqrt(5.0) - 1.0) / 2.0;
  double lo = -V, hi = V, x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), f1 = slack(x1), f2 = slack(x2);
  for (int k = 0; k < 80 && hi - lo > 1e-12 * V; ++k) {
    if (f1 >= f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = slack(x1);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = slack(x2);
    }
  }
  const double best = f1 >= f2 ? x1 : x2;
  if (slack(best) < 0.0) return out;
  auto edge = [&](double inside, double outside) {
    if (slack(outside) >= 0.0) return outside;
    for (int k = 0; k < 80 && std::abs(outside - inside) > 1e-13 * V; ++k) {
      const double mid = 0.5 * (inside + outside);
      (slack(mid) >= 0.0 ? inside : outside) = mid;
    }
    return inside;
  };
  const double v_lo = edge(best, -V), v_hi = edge(best, V);
  // Every sign change of the end position's error across the interval, refined by bisection; of
  // the s-curves that end at the target, the one with the least ∫α² within the velocity limit.
  constexpr int kSamples = 64;
  double prev_v = v_lo, prev_e = candidate(start, target, T, v_lo, L).error;
  double least = std::numeric_limits<double>::infinity();
  for (int i = 1; i <= kSamples; ++i) {
    const double v = v_lo + (v_hi - v_lo) * i / kSamples;
    const double e = candidate(start, target, T, v, L).error;
    if (std::isfinite(prev_e) && std::isfinite(e) && (prev_e <= 0.0) != (e <= 0.0)) {
      double a = prev_v, b = v, ea = prev_e;
      for (int k = 0; k < 100 && std::abs(b - a) > 1e-15 * std::max(V, 1.0); ++k) {
        const double mid = 0.5 * (a + b), em = candidate(start, target, T, mid, L).error;
        if (!std::isfinite(em)) break;
        if ((em <= 0.0) == (ea <= 0.0)) {
          a = mid, ea = em;
        } else {
          b = mid;
        }
      }
      const double vc = 0.5 * (a + b);
      const Candidate c = candidate(start, target, T, vc, L);
      if (std::isfinite(c.error) && std::abs(c.error) <= 1e-9 * std::max(1.0, std::abs(target.position))) {
        const Profile p = build(c, vc);
        if (p.peak_velocity() <= V * (1.0 + 1e-9) && p.integral_acceleration_squared() < least) {
          least = p.integral_acceleration_squared();
          out.profile = p;
          out.result = FromStateResult::kOk;
          out.velocity_binds = std::abs(vc) >= V * (1.0 - 1e-12);
        }
      }
    }
    prev_v = v;
    prev_e = e;
  }
  return out;
}

double shortest_scurve_from_state(const MotionState& start, const Target& target, const Limits& limits, double from_s,
                                  double horizon_s) noexcept {
  auto fits = [&](double T) { return plan_scurve_from_state(start, target, T, limits).result == FromStateResult::kOk; };
  const double floor_s = shortest_from_state(start, target, limits, from_s, horizon_s);
  if (!std::isfinite(floor_s)) return floor_s;
  double lo = std::max(from_s, floor_s), hi = lo;
  if (fits(lo)) return lo;
  for (int i = 0; i < 80 && !fits(hi); ++i) {
    lo = hi;
    hi = hi * 1.5 + 1e-9;
    if (hi > horizon_s) return std::numeric_limits<double>::infinity();
  }
  if (!fits(hi)) return std::numeric_limits<double>::infinity();
  for (int i = 0; i < 100 && hi - lo > 1e-9 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (fits(mid) ? hi : lo) = mid;
  }
  return hi;
}

FromStatePlan plan_from_state_as(Kind kind, const MotionState& start, const Target& target, double duration_s,
                                 const Limits& limits) noexcept {
  if (kind == Kind::kOptimal) return plan_from_state(start, target, duration_s, limits);
  if (kind == Kind::kSCurve) return plan_scurve_from_state(start, target, duration_s, limits);
  return {};
}

double shortest_from_state_as(Kind kind, const MotionState& start, const Target& target, const Limits& limits,
                              double from_s, double horizon_s) noexcept {
  if (kind == Kind::kOptimal) return shortest_from_state(start, target, limits, from_s, horizon_s);
  if (kind == Kind::kSCurve) return shortest_scurve_from_state(start, target, limits, from_s, horizon_s);
  return kNaN;
}

}  // namespace joule::profiles
