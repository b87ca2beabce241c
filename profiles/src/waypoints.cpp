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

// The plan at the knots' times without a jerk limit: the optimum, or false.
bool plan_at(Knots& q, double k, Profile& out) noexcept {
  const std::span<const double> t(q.t.data(), q.n + 1), theta(q.theta.data(), q.n + 1);
  if (!solve(t, theta, k, std::span<double>(q.acc.data(), q.n + 1), std::span<double>(q.vel.data(), q.n + 1)))
    return false;
  out = build(q, k);
  return true;
}

// ---- With a jerk limit ------------------------------------------------------------------------
// The acceleration must start and end at 0 and change at most J per second, so every feasible α
// lies in the envelope |α(t)| <= U(t) = J·min(t, T − t). The multiplier of the waypoints'
// moments, ℓ(t) = p_0 + Σ_j p_j·(t_j − t)_+ (piecewise linear, a kink at each waypoint), makes
// α = clip(ℓ, −U, U) the least ∫α² among all α in the envelope with the same moments, since ∫ℓα
// is the same for all of them: where ℓ's slope is within J wherever it is not clipped, that α is
// jerk-limited and so the optimum under the jerk limit (the cubic spline with jerk-limited ramps
// at its ends). p is the minimiser of the convex dual Φ(p) = ∫ψ(ℓ) − p·b (ψ(ℓ) = ℓα − α²/2), whose
// gradient is the moments' error and whose Hessian is the Gram matrix of the moments' functions
// where ℓ is not clipped: Newton's method with a backtracking line search, at most 60 steps.
// Where ℓ's slope exceeds J the jerk binds inside the move as well: refused, as a binding
// acceleration or velocity limit is.

struct JerkPiece {
  double from_s = 0.0, to_s = 0.0;
  double alpha_from = 0.0, alpha_to = 0.0;  // α, linear over the piece
  double ell_from = 0.0, ell_to = 0.0;      // ℓ
  bool active = false;                      // α = ℓ (not clipped to the envelope)
  std::size_t interval = 0;                 // the waypoints' interval it lies in
};
constexpr std::size_t kMaxJerkPieces = 3 * (kMaxWaypoints + 2);
constexpr std::size_t kMaxMoments = kMaxWaypoints + 1;
using MomentVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxMoments, 1>;
using MomentMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxMoments, kMaxMoments>;

struct JerkShape {
  std::array<JerkPiece, kMaxJerkPieces> pieces{};
  std::size_t count = 0;
};

// The moments' functions: g_0 = 1 (the velocity change), g_j = (t_j − t)_+ (the position at t_j).
double moment_fn(const Knots& q, std::size_t j, double t) noexcept { return j == 0 ? 1.0 : std::max(q.t[j] - t, 0.0); }
double multiplier(const Knots& q, const MomentVector& p, double t) noexcept {
  double ell = p(0);
  for (std::size_t j = 1; j <= q.n; ++j) ell += p(static_cast<Eigen::Index>(j)) * std::max(q.t[j] - t, 0.0);
  return ell;
}

// α = clip(ℓ, −U, U) as pieces on which α, ℓ and the moments' functions are all linear.
void clip_shape(const Knots& q, double jerk, const MomentVector& p, JerkShape& out) noexcept {
  const double T = q.t[q.n];
  const auto env = [&](double t) { return jerk * std::min(t, T - t); };
  std::array<double, kMaxWaypoints + 2> cuts{};
  std::size_t nc = 0;
  for (std::size_t i = 0; i <= q.n; ++i) {
    if (nc > 0 && q.t[i] > 0.5 * T && cuts[nc - 1] < 0.5 * T) cuts[nc++] = 0.5 * T;
    cuts[nc++] = q.t[i];
  }
  out.count = 0;
  std::size_t interval = 0;
  for (std::size_t c = 0; c + 1 < nc; ++c) {
    const double a = cuts[c], b = cuts[c + 1];
    if (!(b > a)) continue;
    while (interval + 1 < q.n && a >= q.t[interval + 1]) ++interval;
    const double la = multiplier(q, p, a), lb = multiplier(q, p, b), ua = env(a), ub = env(b);
    std::array<double, 4> at{a, 0.0, 0.0, 0.0};
    std::size_t na = 1;
    for (const double sign : {1.0, -1.0}) {  // where ℓ crosses +U, then −U
      const double da = la - sign * ua, db = lb - sign * ub;
      if ((da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0)) at[na++] = a + (b - a) * da / (da - db);
    }
    if (na == 3 && at[2] < at[1]) std::swap(at[1], at[2]);
    at[na++] = b;
    for (std::size_t k = 0; k + 1 < na; ++k) {
      const double x0 = at[k], x1 = at[k + 1];
      if (!(x1 > x0) || out.count == kMaxJerkPieces) continue;
      const auto lin = [&](double x) { return la + (lb - la) * (x - a) / (b - a); };
      const auto envl = [&](double x) { return ua + (ub - ua) * (x - a) / (b - a); };
      const double xm = 0.5 * (x0 + x1), lm = lin(xm), um = envl(xm);
      JerkPiece& piece = out.pieces[out.count++];
      piece.from_s = x0;
      piece.to_s = x1;
      piece.ell_from = lin(x0);
      piece.ell_to = lin(x1);
      piece.active = lm > -um && lm < um;
      piece.interval = interval;
      if (piece.active) {
        piece.alpha_from = piece.ell_from;
        piece.alpha_to = piece.ell_to;
      } else {
        const double sign = lm >= um ? 1.0 : -1.0;
        piece.alpha_from = sign * envl(x0);
        piece.alpha_to = sign * envl(x1);
      }
    }
  }
}

// Simpson's rule: exact for the products of two linear functions integrated here.
template <class F>
double simpson(const JerkPiece& s, F f) noexcept {
  const double m = 0.5 * (s.from_s + s.to_s);
  return (s.to_s - s.from_s) / 6.0 * (f(s.from_s, 0.0) + 4.0 * f(m, 0.5) + f(s.to_s, 1.0));
}

// The dual's value Φ, its gradient (the moments' errors) and, with `gram`, its Hessian.
double dual(const Knots& q, const JerkShape& shape, const MomentVector& p, const MomentVector& b,
            MomentVector& gradient, MomentMatrix* gram) noexcept {
  const auto n = static_cast<Eigen::Index>(q.n + 1);
  gradient.setZero(n);
  if (gram) gram->setZero(n, n);
  double phi = 0.0;
  for (std::size_t s = 0; s < shape.count; ++s) {
    const JerkPiece& piece = shape.pieces[s];
    const auto alpha = [&](double u) { return piece.alpha_from + (piece.alpha_to - piece.alpha_from) * u; };
    const auto ell = [&](double u) { return piece.ell_from + (piece.ell_to - piece.ell_from) * u; };
    phi += simpson(piece, [&](double, double u) { return ell(u) * alpha(u) - 0.5 * alpha(u) * alpha(u); });
    for (Eigen::Index j = 0; j < n; ++j) {
      const auto gj = static_cast<std::size_t>(j);
      gradient(j) += simpson(piece, [&](double t, double u) { return moment_fn(q, gj, t) * alpha(u); });
      if (!gram || !piece.active) continue;
      for (Eigen::Index k = 0; k <= j; ++k) {
        const auto gk = static_cast<std::size_t>(k);
        (*gram)(j, k) += simpson(piece, [&](double t, double) { return moment_fn(q, gj, t) * moment_fn(q, gk, t); });
      }
    }
  }
  if (gram) *gram = gram->selfadjointView<Eigen::Lower>();
  gradient -= b;
  return phi - p.dot(b);
}

enum class JerkSolve : std::uint8_t { kOk, kSlopeBeyondJerk, kUnreachable };

// The jerk-limited optimum at the knots' times as pieces; kSlopeBeyondJerk sets `interval` to
// where ℓ's slope is steepest beyond J, kUnreachable to the waypoint with the largest error.
JerkSolve solve_jerk(const Knots& q, double jerk, JerkShape& shape, std::size_t& interval) noexcept {
  const auto n = static_cast<Eigen::Index>(q.n + 1);
  MomentVector b(n), p = MomentVector::Zero(n), g(n), g_try(n), step(n), p_try(n);
  b(0) = 0.0;
  double scale = 0.0;
  for (std::size_t j = 1; j <= q.n; ++j) {
    b(static_cast<Eigen::Index>(j)) = q.theta[j];
    scale = std::max(scale, std::abs(q.theta[j]));
  }
  const double T = q.t[q.n];
  const double tolerance = 1e-12 * std::max(scale, 1e-9);
  MomentMatrix gram(n, n);
  bool settled = false;
  double last_err = std::numeric_limits<double>::infinity();
  for (int it = 0; it < 60 && !settled; ++it) {
    clip_shape(q, jerk, p, shape);
    const double phi = dual(q, shape, p, b, g, &gram);
    double err = std::abs(g(0)) * T;
    for (Eigen::Index j = 1; j < n; ++j) err = std::max(err, std::abs(g(j)));
    // Settled at the tolerance, or where rounding stops the error falling within 1000 times it.
    if (err <= tolerance || (err <= 1e3 * tolerance && err >= 0.5 * last_err)) {
      settled = true;
      break;
    }
    last_err = err;
    const double ridge = 1e-13 * std::max(gram.trace(), 1e-300);
    gram.diagonal().array() += ridge;
    step = -gram.ldlt().solve(g);
    if (!step.allFinite()) break;
    const double slope = g.dot(step);
    double t = 1.0;
    bool moved = false;
    for (int ls = 0; ls < 50; ++ls, t *= 0.5) {
      p_try = p + t * step;
      clip_shape(q, jerk, p_try, shape);
      const double phi_try = dual(q, shape, p_try, b, g_try, nullptr);
      // Near the optimum Φ's decrease is below its rounding: a step that shrinks the error will do.
      double err_try = std::abs(g_try(0)) * T;
      for (Eigen::Index j = 1; j < n; ++j) err_try = std::max(err_try, std::abs(g_try(j)));
      if (phi_try <= phi + 1e-4 * t * slope || err_try < 0.5 * err) {
        moved = true;
        break;
      }
    }
    if (!moved) break;
    p = p_try;
  }
  clip_shape(q, jerk, p, shape);
  if (!settled) {
    (void)dual(q, shape, p, b, g, nullptr);
    Eigen::Index worst = 0;
    g.cwiseAbs().maxCoeff(&worst);
    interval = worst == 0 ? q.n - 1 : static_cast<std::size_t>(worst) - 1;
    return JerkSolve::kUnreachable;
  }
  double steepest = jerk * (1.0 + 1e-9);
  bool beyond = false;
  for (std::size_t s = 0; s < shape.count; ++s) {
    const JerkPiece& piece = shape.pieces[s];
    if (!piece.active) continue;
    const double slope = std::abs(piece.ell_to - piece.ell_from) / (piece.to_s - piece.from_s);
    if (slope > steepest) {
      steepest = slope;
      interval = piece.interval;
      beyond = true;
    }
  }
  return beyond ? JerkSolve::kSlopeBeyondJerk : JerkSolve::kOk;
}

// The pieces as a profile (constant jerk each, equal neighbours merged); false when more than
// kMaxSegments remain.
bool build_jerk(const JerkShape& shape, Profile& out) noexcept {
  std::array<Segment, kMaxSegments> segs{};
  std::size_t count = 0;
  double pos = 0.0, vel = 0.0;
  for (std::size_t s = 0; s < shape.count; ++s) {
    const JerkPiece& piece = shape.pieces[s];
    const double h = piece.to_s - piece.from_s;
    const double jerk = (piece.alpha_to - piece.alpha_from) / h;
    if (count > 0) {
      Segment& last = segs[count - 1];
      // Merged only where the merged segment's acceleration stays on the piece's to rounding (a
      // looser test left steps that made the profile's jerk infinite).
      if (std::abs(last.jerk - jerk) * h <=
          1e-13 * std::max({1.0, std::abs(piece.alpha_from), std::abs(piece.alpha_to)})) {
        last.duration_s += h;
        pos += vel * h + piece.alpha_from * h * h / 2.0 + jerk * h * h * h / 6.0;
        vel += 0.5 * (piece.alpha_from + piece.alpha_to) * h;
        continue;
      }
    }
    if (count == kMaxSegments) return false;
    Segment& seg = segs[count++];
    seg.duration_s = h;
    seg.position = pos;
    seg.velocity = vel;
    seg.acceleration = piece.alpha_from;
    seg.jerk = jerk;
    pos += vel * h + piece.alpha_from * h * h / 2.0 + jerk * h * h * h / 6.0;
    vel += 0.5 * (piece.alpha_from + piece.alpha_to) * h;
  }
  out = Profile::from_segments(Kind::kOptimal, std::span<const Segment>(segs.data(), count));
  return true;
}

// Any plan at the knots' times: with a jerk limit the jerk-limited shape (solve_jerk), else the
// optimum with friction. kJerkBinds still leaves the plan that breaks the limit in `out`, and
// `interval` where it does.
enum class At : std::uint8_t { kOk, kSingular, kJerkBinds };
At plan_any(Knots& q, double k, const Limits& L, Profile& out, std::size_t& interval) noexcept {
  if (!L.has_jerk()) return plan_at(q, k, out) ? At::kOk : At::kSingular;
  JerkShape shape;
  const JerkSolve r = solve_jerk(q, L.jerk, shape, interval);
  const bool built = build_jerk(shape, out);
  if (r != JerkSolve::kOk) return At::kJerkBinds;
  return built ? At::kOk : At::kSingular;
}

// How far each limit is exceeded in the interval, as the factor its time would have to stretch
// by (exact without friction and jerk limit: velocity ∝ 1/s, acceleration 1/s², jerk 1/s³).
struct Excess {
  double scale = 0.0;
  std::size_t interval = 0;
  WaypointLimit limit = WaypointLimit::kNone;
};
Excess excess(const Profile& p, const Knots& q, const Limits& L) noexcept {
  Excess worst;
  const auto segs = p.segments();
  std::size_t interval = 0;
  auto take = [&](double s, WaypointLimit what) {
    if (s > worst.scale) worst = {s, interval, what};
  };
  for (std::size_t i = 0; i < segs.size(); ++i) {
    while (interval + 1 < q.n && segs[i].start_s >= q.t[interval + 1] * (1.0 - 1e-12)) ++interval;
    const Profile one = Profile::from_segments(Kind::kOptimal, segs.subspan(i, 1));
    if (L.has_velocity()) take(one.peak_velocity() / L.velocity, WaypointLimit::kVelocity);
    if (L.has_acceleration()) take(std::sqrt(one.peak_acceleration() / L.acceleration), WaypointLimit::kAcceleration);
    if (L.has_jerk()) take(std::cbrt(one.peak_jerk() / L.jerk), WaypointLimit::kJerk);
  }
  return worst;
}

bool within(const Profile& p, const Limits& L) noexcept {
  const double tol = 1.0 + 1e-9;
  return !(L.has_velocity() && p.peak_velocity() > L.velocity * tol) &&
         !(L.has_acceleration() && p.peak_acceleration() > L.acceleration * tol) &&
         !(L.has_jerk() && p.peak_jerk() > L.jerk * tol);
}

// The least uniform stretch of the times that meets the limits: closed form without friction and
// jerk limit, else bisection on it (the optimum's shape changes with the times).
double shortest_scale(const Knots& q, double k, const Limits& L, double first_guess) noexcept {
  if (!(k > 0.0) && !L.has_jerk()) return first_guess;
  Knots s = q;
  Profile p;
  auto feasible = [&](double f) {
    for (std::size_t i = 0; i <= q.n; ++i) s.t[i] = q.t[i] * f;
    std::size_t interval = 0;
    return plan_any(s, k, L, p, interval) == At::kOk && within(p, L);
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
  std::size_t interval = 0;
  const At at = plan_any(q, k, L, out.profile, interval);
  if (at == At::kSingular) return out;  // kInvalid
  out.copper_integral = copper(out.profile, k);
  if (at == At::kOk && within(out.profile, L)) {
    out.result = WaypointResult::kOk;
    return out;
  }
  const Excess e = at == At::kJerkBinds ? Excess{1.0, interval, WaypointLimit::kJerk} : excess(out.profile, q, L);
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
  const WaypointAxis axis{waypoints, friction_rate_per_s, limits, 1.0};
  WaypointPlan out;
  plan_waypoints_free_times(std::span<const WaypointAxis>(&axis, 1), std::span<WaypointPlan>(&out, 1));
  return out;
}

bool plan_waypoints_free_times(std::span<const WaypointAxis> axes, std::span<WaypointPlan> out) noexcept {
  for (WaypointPlan& o : out) o = WaypointPlan{};
  if (axes.empty() || axes.size() > kMaxWaypointAxes || out.size() != axes.size()) return false;
  std::array<Knots, kMaxWaypointAxes> knots{};
  std::array<double, kMaxWaypointAxes> rate{};
  const std::size_t count = axes.size();
  for (std::size_t a = 0; a < count; ++a) {
    rate[a] = std::max(0.0, axes[a].friction_rate_per_s);
    if (!knots_of(axes[a].waypoints, knots[a]) || !finite(rate[a]) || !finite(axes[a].copper_weight) ||
        !(axes[a].copper_weight > 0.0) || knots[a].n != knots[0].n) {
      return false;
    }
  }
  Knots& q = knots[0];
  const double T = q.t[q.n];
  if (!(T > 0.0)) return false;
  const std::size_t n = q.n;
  // The shared times, copied to every axis's knots.
  const auto set_times = [&](const std::array<double, kMaxWaypoints + 1>& t) {
    for (std::size_t a = 0; a < count; ++a) knots[a].t = t;
  };
  std::array<double, kMaxWaypoints + 1> times{};
  // Quasi-Newton (BFGS) over the intervals' log-shares z: h_i = T·e^(z_i)/Σe^z keeps every
  // interval positive and the sum T; central differences for the gradient, a backtracking line
  // search, at most kIterations steps. The cost is the axes' copper, each by its weight.
  const auto nn = static_cast<Eigen::Index>(n);
  using Small = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, static_cast<int>(kMaxWaypoints), 1>;
  using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                                    static_cast<int>(kMaxWaypoints), static_cast<int>(kMaxWaypoints)>;
  Profile p;
  double unit = 1.0;
  auto cost = [&](const Small& z) {
    const double top = z.maxCoeff();
    double sum = 0.0;
    for (Eigen::Index i = 0; i < nn; ++i) sum += std::exp(z(i) - top);
    double at = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      at += T * std::exp(z(static_cast<Eigen::Index>(i)) - top) / sum;
      times[i + 1] = at;
    }
    times[n] = T;
    set_times(times);
    double c = 0.0;
    for (std::size_t a = 0; a < count; ++a) {
      std::size_t interval = 0;
      if (plan_any(knots[a], rate[a], axes[a].limits, p, interval) != At::kOk)
        return std::numeric_limits<double>::infinity();
      c += axes[a].copper_weight * copper(p, rate[a]);
    }
    return c / unit;
  };
  // First guesses: each interval's share of T grows with a power of its largest (weighted)
  // distance: the root (a cubic's copper falls with the cube of its time, its distance's square),
  // the cube root (the time a jerk limit needs), the distance itself (a velocity limit's) and none
  // (equal shares), each share at least 1 % of the mean. The cheapest that fits the limits is
  // where the search starts (a start beyond a limit costs infinity and cannot move).
  Small z(nn), candidate(nn);
  double first = std::numeric_limits<double>::infinity();
  for (const double power : {0.5, 1.0 / 3.0, 1.0, 0.0}) {
    std::array<double, kMaxWaypoints> share{};
    double total = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t a = 0; a < count; ++a) {
        const Knots& k = knots[a];
        const double d = std::sqrt(axes[a].copper_weight) * std::abs(k.theta[i + 1] - k.theta[i]);
        share[i] = std::max(share[i], power == 0.0 ? 1.0 : std::pow(d, power));
      }
      total += share[i];
    }
    const double floor_share = total > 0.0 ? 0.01 * total / static_cast<double>(n) : 1.0;
    total = 0.0;
    for (std::size_t i = 0; i < n; ++i) total += (share[i] = std::max(share[i], floor_share));
    for (std::size_t i = 0; i < n; ++i) candidate(static_cast<Eigen::Index>(i)) = std::log(share[i] / total);
    const double c = cost(candidate);
    if (c < first || (power == 0.5 && !std::isfinite(first))) {
      first = c;
      z = candidate;
    }
  }
  // And the first axis's own times, where they increase within (0, T): free times then never cost
  // more than they do, and are never refused where they fit.
  const std::span<const Waypoint> given = axes[0].waypoints;
  bool increasing = n > 1;
  for (std::size_t i = 0; i + 1 < n && increasing; ++i)
    increasing = given[i].at_s > (i == 0 ? 0.0 : given[i - 1].at_s) && given[i].at_s < T;
  if (increasing) {
    for (std::size_t i = 0; i < n; ++i) {
      const double h = (i + 1 < n ? given[i].at_s : T) - (i == 0 ? 0.0 : given[i - 1].at_s);
      candidate(static_cast<Eigen::Index>(i)) = std::log(h / T);
    }
    const double c = cost(candidate);
    if (c < first) {
      first = c;
      z = candidate;
    }
  }
  // The cost in units of the first guess's, so that the first steps are of the size of z.
  if (std::isfinite(first) && first > 0.0) unit = first;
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
  for (int it = 0; it < kIterations && n > 1 && std::isfinite(f) && g.allFinite(); ++it) {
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
  for (std::size_t a = 0; a < count; ++a) out[a] = finish(knots[a], rate[a], axes[a].limits);
  return true;
}

}  // namespace joule::profiles
