// SPDX-License-Identifier: Apache-2.0
// The least-copper move through timed waypoints (waypoints.hpp).

#include "joule/profiles/waypoints.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "arc.hpp"

namespace joule::profiles {
namespace {

constexpr std::size_t kMaxUnknowns = 2 * kMaxWaypoints;
using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxUnknowns, kMaxUnknowns>;
using Vector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxUnknowns, 1>;

bool finite(double x) noexcept { return std::isfinite(x); }

// An arc's change over its interval h per unit of its start (a) or end (b) acceleration.
struct Weights {
  double position_a, velocity_a, position_b, velocity_b;
};
Weights weights(double k, double h) noexcept {
  const detail::ArcState a = detail::Arc(k, h, 0.0, 1.0, 0.0).at(h);
  const detail::ArcState b = detail::Arc(k, h, 0.0, 0.0, 1.0).at(h);
  return {a.position, a.velocity, b.position, b.velocity};
}

// The optimum at the times `t` (t[0] = 0 the start, then one per waypoint) as the knots'
// accelerations and velocities; false when the system is singular (it is not for h > 0).
bool solve(std::span<const double> t, std::span<const double> theta, double k, std::span<double> acc,
           std::span<double> vel) noexcept {
  const std::size_t n = t.size() - 1;  // intervals
  const auto m = static_cast<Eigen::Index>(2 * n);
  Matrix a = Matrix::Zero(m, m);
  Vector rhs = Vector::Zero(m);
  // Unknowns: α_0 … α_n at columns 0 … n, v_1 … v_(n−1) at columns n+1 … 2n−1.
  const auto col_v = [n](std::size_t i) { return static_cast<Eigen::Index>(n + i); };
  for (std::size_t i = 0; i < n; ++i) {
    const double h = t[i + 1] - t[i];
    const Weights w = weights(k, h);
    const auto rv = static_cast<Eigen::Index>(2 * i), rp = rv + 1;
    const auto ai = static_cast<Eigen::Index>(i), ab = ai + 1;
    // v_(i+1) − v_i = ga α_i + gb α_(i+1)
    a(rv, ai) = -w.velocity_a;
    a(rv, ab) = -w.velocity_b;
    if (i + 1 < n) a(rv, col_v(i + 1)) = 1.0;
    if (i > 0) a(rv, col_v(i)) = -1.0;
    // θ_(i+1) − θ_i = v_i h + wa α_i + wb α_(i+1)
    a(rp, ai) = w.position_a;
    a(rp, ab) = w.position_b;
    if (i > 0) a(rp, col_v(i)) = h;
    rhs(rp) = theta[i + 1] - theta[i];
  }
  const Eigen::PartialPivLU<Matrix> lu(a);
  const Vector x = lu.solve(rhs);
  if (!x.allFinite()) return false;
  for (std::size_t i = 0; i <= n; ++i) acc[i] = x(static_cast<Eigen::Index>(i));
  vel[0] = vel[n] = 0.0;
  for (std::size_t i = 1; i < n; ++i) vel[i] = x(col_v(i));
  return true;
}

struct Knots {
  std::array<double, kMaxWaypoints + 1> t{}, theta{}, acc{}, vel{};
  std::size_t n = 0;  // intervals
};

Profile build(const Knots& q, double k) noexcept {
  std::array<Segment, kMaxSegments> segs{};
  for (std::size_t i = 0; i < q.n; ++i) {
    Segment& s = segs[i];
    s.duration_s = q.t[i + 1] - q.t[i];
    s.position = q.theta[i];
    s.velocity = q.vel[i];
    s.acceleration = q.acc[i];
    if (k > 0.0) {
      s.rate = k;
      s.end_acceleration = q.acc[i + 1];
    } else {
      s.jerk = (q.acc[i + 1] - q.acc[i]) / s.duration_s;
    }
  }
  return Profile::from_segments(Kind::kOptimal, std::span<const Segment>(segs.data(), q.n));
}

double copper(const Profile& p, double k) noexcept {
  return p.integral_acceleration_squared() + k * k * p.integral_velocity_squared();
}

// The plan at the knots' times: the optimum, its copper, or false.
bool plan_at(Knots& q, double k, Profile& out) noexcept {
  const std::span<const double> t(q.t.data(), q.n + 1), theta(q.theta.data(), q.n + 1);
  if (!solve(t, theta, k, std::span<double>(q.acc.data(), q.n + 1), std::span<double>(q.vel.data(), q.n + 1)))
    return false;
  out = build(q, k);
  return true;
}

// How far each limit is exceeded in the interval, as the factor its time would have to stretch
// by (exact without friction: velocity ∝ 1/s, acceleration 1/s², jerk 1/s³).
struct Excess {
  double scale = 0.0;
  std::size_t interval = 0;
  WaypointLimit limit = WaypointLimit::kNone;
};
Excess excess(const Profile& p, const Limits& L) noexcept {
  Excess worst;
  const auto segs = p.segments();
  auto take = [&](double s, std::size_t i, WaypointLimit what) {
    if (s > worst.scale) worst = {s, i, what};
  };
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Profile one = Profile::from_segments(Kind::kOptimal, segs.subspan(i, 1));
    if (L.has_velocity()) take(one.peak_velocity() / L.velocity, i, WaypointLimit::kVelocity);
    if (L.has_acceleration())
      take(std::sqrt(one.peak_acceleration() / L.acceleration), i, WaypointLimit::kAcceleration);
    if (L.has_jerk()) take(std::cbrt(one.peak_jerk() / L.jerk), i, WaypointLimit::kJerk);
  }
  return worst;
}

bool within(const Profile& p, const Limits& L) noexcept {
  const double tol = 1.0 + 1e-9;
  return !(L.has_velocity() && p.peak_velocity() > L.velocity * tol) &&
         !(L.has_acceleration() && p.peak_acceleration() > L.acceleration * tol) &&
         !(L.has_jerk() && p.peak_jerk() > L.jerk * tol);
}

// The least uniform stretch of the times that meets the limits: closed form without friction,
// bisection on it with (the optimum's shape changes with the times).
double shortest_scale(const Knots& q, double k, const Limits& L, double first_guess) noexcept {
  if (!(k > 0.0)) return first_guess;
  Knots s = q;
  Profile p;
  auto feasible = [&](double f) {
    for (std::size_t i = 0; i <= q.n; ++i) s.t[i] = q.t[i] * f;
    return plan_at(s, k, p) && within(p, L);
  };
  double lo = 1.0, hi = std::max(first_guess, 1.0 + 1e-12);
  for (int i = 0; i < 60 && !feasible(hi); ++i) {
    lo = hi;
    hi *= 2.0;
  }
  for (int i = 0; i < 60 && hi / lo > 1.0 + 1e-12; ++i) {
    const double mid = std::sqrt(lo * hi);
    (feasible(mid) ? hi : lo) = mid;
  }
  return hi;
}

// Input checks and the knots (times from the waypoints, or only the last one's with free times).
bool knots_of(std::span<const Waypoint> w, Knots& q) noexcept {
  if (w.empty() || w.size() > kMaxWaypoints) return false;
  q.n = w.size();
  q.t[0] = q.theta[0] = 0.0;
  for (std::size_t i = 0; i < w.size(); ++i) {
    if (!finite(w[i].at_s) || !finite(w[i].position_rad)) return false;
    q.t[i + 1] = w[i].at_s;
    q.theta[i + 1] = w[i].position_rad;
  }
  return true;
}

WaypointPlan finish(Knots& q, double k, const Limits& L) noexcept {
  WaypointPlan out;
  out.count = q.n;
  for (std::size_t i = 0; i < q.n; ++i) out.times_s[i] = q.t[i + 1];
  if (!plan_at(q, k, out.profile)) return out;  // kInvalid
  out.copper_integral = copper(out.profile, k);
  // The acceleration steps at both ends (from rest and back to it): no jerk limit holds there.
  const double a_ends = std::max(std::abs(q.acc[0]), std::abs(q.acc[q.n]));
  if (L.has_jerk() && a_ends > 1e-9 * std::max(1.0, out.profile.peak_acceleration())) {
    out.result = WaypointResult::kInfeasible;
    out.binding_waypoint = std::abs(q.acc[0]) >= std::abs(q.acc[q.n]) ? 0 : q.n - 1;
    out.binding_limit = WaypointLimit::kJerk;
    out.shortest_scale = std::numeric_limits<double>::infinity();
    return out;
  }
  if (within(out.profile, L)) {
    out.result = WaypointResult::kOk;
    return out;
  }
  const Excess e = excess(out.profile, L);
  out.result = WaypointResult::kInfeasible;
  out.binding_waypoint = e.interval;
  out.binding_limit = e.limit;
  out.shortest_scale = shortest_scale(q, k, L, std::max(e.scale, 1.0));
  return out;
}

}  // namespace

const char* to_string(WaypointLimit limit) noexcept {
  switch (limit) {
    case WaypointLimit::kNone: return "none";
    case WaypointLimit::kVelocity: return "velocity";
    case WaypointLimit::kAcceleration: return "acceleration";
    case WaypointLimit::kJerk: return "jerk";
  }
  return "?";
}

WaypointPlan plan_waypoints(std::span<const Waypoint> waypoints, double friction_rate_per_s,
                            const Limits& limits) noexcept {
  Knots q;
  const double k = std::max(0.0, friction_rate_per_s);
  if (!knots_of(waypoints, q) || !finite(k)) return {};
  for (std::size_t i = 0; i < q.n; ++i) {
    if (!(q.t[i + 1] > q.t[i])) return {};
  }
  return finish(q, k, limits);
}

WaypointPlan plan_waypoints_free_times(std::span<const Waypoint> waypoints, double friction_rate_per_s,
                                       const Limits& limits) noexcept {
  Knots q;
  const double k = std::max(0.0, friction_rate_per_s);
  if (!knots_of(waypoints, q) || !finite(k)) return {};
  const double T = q.t[q.n];
  if (!(T > 0.0)) return {};
  // A first guess: each interval's share of T grows with the root of its distance (a cubic's
  // copper falls with the cube of its time, its distance's square), never below 1 % of a share.
  double total = 0.0;
  std::array<double, kMaxWaypoints> share{};
  for (std::size_t i = 0; i < q.n; ++i) {
    share[i] = std::sqrt(std::abs(q.theta[i + 1] - q.theta[i]));
    total += share[i];
  }
  const double floor_share = total > 0.0 ? 0.01 * total / static_cast<double>(q.n) : 1.0;
  total = 0.0;
  for (std::size_t i = 0; i < q.n; ++i) total += (share[i] = std::max(share[i], floor_share));
  for (std::size_t i = 0; i < q.n; ++i) q.t[i + 1] = q.t[i] + T * share[i] / total;
  q.t[q.n] = T;
  // Quasi-Newton (BFGS) over the intervals' log-shares z: h_i = T·e^(z_i)/Σe^z keeps every
  // interval positive and the sum T; central differences for the gradient, a backtracking line
  // search, at most kIterations steps.
  const std::size_t n = q.n;
  const auto nn = static_cast<Eigen::Index>(n);
  using Small = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, static_cast<int>(kMaxWaypoints), 1>;
  using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                                    static_cast<int>(kMaxWaypoints), static_cast<int>(kMaxWaypoints)>;
  Profile p;
  auto cost = [&](const Small& z) {
    const double top = z.maxCoeff();
    double sum = 0.0;
    for (Eigen::Index i = 0; i < nn; ++i) sum += std::exp(z(i) - top);
    double at = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      at += T * std::exp(z(static_cast<Eigen::Index>(i)) - top) / sum;
      q.t[i + 1] = at;
    }
    q.t[n] = T;
    return plan_at(q, k, p) ? copper(p, k) : std::numeric_limits<double>::infinity();
  };
  Small z(nn);
  for (std::size_t i = 0; i < n; ++i) z(static_cast<Eigen::Index>(i)) = std::log(share[i] / total);
  auto gradient = [&](const Small& at, Small& g) {
    constexpr double kStep = 1e-6;
    Small x = at;
    for (Eigen::Index i = 0; i < nn; ++i) {
      x(i) = at(i) + kStep;
      const double up = cost(x);
      x(i) = at(i) - kStep;
      const double down = cost(x);
      x(i) = at(i);
      g(i) = (up - down) / (2.0 * kStep);
    }
  };
  constexpr int kIterations = 100;
  double f = cost(z);
  Small g(nn), g_next(nn), step(nn), z_next(nn);
  gradient(z, g);
  SmallMatrix h = SmallMatrix::Identity(nn, nn);
  for (int it = 0; it < kIterations && n > 1 && std::isfinite(f); ++it) {
    step = -(h * g);
    double slope = g.dot(step);
    if (!(slope < 0.0)) {  // not a descent direction: start the curvature again
      h.setIdentity();
      step = -g;
      slope = -g.squaredNorm();
    }
    if (!(-slope > 1e-14 * std::max(f, 1e-300))) break;
    double t = 1.0, f_next = f;
    for (int ls = 0; ls < 40; ++ls, t *= 0.5) {
      z_next = z + t * step;
      f_next = cost(z_next);
      if (f_next <= f + 1e-4 * t * slope) break;
    }
    if (!(f_next < f)) break;
    gradient(z_next, g_next);
    const Small s_k = z_next - z, y_k = g_next - g;
    const double sy = s_k.dot(y_k);
    if (sy > 1e-300) {
      const Small hy = h * y_k;
      const double yhy = y_k.dot(hy);
      h += ((sy + yhy) / (sy * sy)) * (s_k * s_k.transpose()) - (hy * s_k.transpose() + s_k * hy.transpose()) / sy;
    }
    const double gain = f - f_next;
    z = z_next;
    g = g_next;
    f = f_next;
    if (gain < 1e-13 * f) break;
  }
  (void)cost(z);  // the knots at the best z
  return finish(q, k, limits);
}

}  // namespace joule::profiles
