// SPDX-License-Identifier: Apache-2.0
// Sampling (ns per sample) and energy-optimal timing (µs per call) for every kind.
// Run: build/benchmarks/profiles_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <random>
#include <vector>

#include "joule/profiles/from_state.hpp"
#include "joule/profiles/plan.hpp"
#include "joule/profiles/waypoints.hpp"

namespace jp = joule::profiles;

namespace {

constexpr std::array kKinds{jp::Kind::kParabolic, jp::Kind::kTrapezoid, jp::Kind::kQuadraticSpline,
                            jp::Kind::kSCurve,    jp::Kind::kAsCurve,   jp::Kind::kOptimal};

jp::Kind kind_of(const benchmark::State& state) { return kKinds[static_cast<std::size_t>(state.range(0))]; }

void label(benchmark::State& state, const char* extra = "") {
  state.SetLabel(std::string(jp::to_string(kind_of(state))) + extra);
}

void BM_Sample(benchmark::State& state) {
  const jp::Limits limits{jp::Limits::kNone, jp::Limits::kNone,
                          kind_of(state) == jp::Kind::kOptimal ? 200.0 : jp::Limits::kNone};
  const jp::Plan plan = jp::plan_move(kind_of(state), 2.0, 1.0, limits);
  double t = 0.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(plan.profile.at(t));
    t += 0.000731;
    if (t > 1.0) t -= 1.0;
  }
  label(state);
}
BENCHMARK(BM_Sample)->DenseRange(0, 5);

// No limit binds: trapezoid, spline and S-curve use their closed-form optima.
void BM_OptimizeUnlimited(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(jp::plan_move(kind_of(state), 2.0, 1.0));
  label(state, " (no limits)");
}
BENCHMARK(BM_OptimizeUnlimited)->DenseRange(0, 5)->Unit(benchmark::kMicrosecond);

// Velocity, acceleration and jerk limits, each binding for some kinds.
void BM_OptimizeLimited(benchmark::State& state) {
  const jp::Limits limits{2.8, 12.0, 400.0};
  const jp::Kind k = kind_of(state);
  if (k == jp::Kind::kParabolic || k == jp::Kind::kTrapezoid) {
    state.SkipWithError("unbounded jerk: no jerk limit can be met");
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(jp::plan_move(k, 2.0, 1.3, limits));
  label(state, " (v, a, j limits)");
}
BENCHMARK(BM_OptimizeLimited)->DenseRange(0, 5)->Unit(benchmark::kMicrosecond);

void BM_OptimizeWithMotor(benchmark::State& state) {
  jp::Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.viscous_nm_s_rad = 1e-4;
  for (auto _ : state) benchmark::DoNotOptimize(jp::plan_move(kind_of(state), 2.0, 1.0, {}, m));
  label(state, " (motor with viscous friction)");
}
BENCHMARK(BM_OptimizeWithMotor)->DenseRange(0, 5)->Unit(benchmark::kMicrosecond);

// The battery objective: arg 1 = η_r (0, 50 or 100 %), η_m 0.9 below 100 %, with viscous friction.
// At ideal efficiencies a quadratic like the copper's; below, each timing costed from its profile.
void BM_OptimizeForBattery(benchmark::State& state) {
  jp::Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.viscous_nm_s_rad = 1e-4;
  m.objective = jp::Objective::kBattery;
  m.regen_efficiency = static_cast<double>(state.range(1)) / 100.0;
  m.motoring_efficiency = state.range(1) == 100 ? 1.0 : 0.9;
  for (auto _ : state) benchmark::DoNotOptimize(jp::plan_move(kind_of(state), 12.0, 0.4, {}, m));
  const std::string extra = " (battery, eta_r " + std::to_string(state.range(1)) + " %)";
  label(state, extra.c_str());
}
BENCHMARK(BM_OptimizeForBattery)->ArgsProduct({{0, 1, 2, 3, 4, 5}, {0, 50, 100}})->Unit(benchmark::kMicrosecond);

// Each call of `plan` on each move timed on its own: the counters are the median and p99 of one
// call.
template <typename Move, typename Plan>
void time_each(benchmark::State& state, const std::vector<Move>& moves, Plan&& plan) {
  std::vector<double> ns;
  ns.reserve(moves.size());
  for (auto _ : state) {
    ns.clear();
    for (const Move& m : moves) {
      const auto t0 = std::chrono::steady_clock::now();
      benchmark::DoNotOptimize(plan(m));
      ns.push_back(std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::sort(ns.begin(), ns.end());
  state.counters["median_us"] = ns[ns.size() / 2] / 1e3;
  state.counters["p99_us"] = ns[ns.size() * 99 / 100] / 1e3;
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(moves.size()));
}

// The random limited moves (θ in [0.1, 20] rad, V in [0.5, 10], A in [1, 50], J in
// [5, 500], T between 1 and 2 times the kind's shortest duration), each call timed on its own:
// the counters are the median and p99 of one plan_move. range(1) = 1 keeps the moves where the
// velocity limit binds, 0 the others.
void BM_PlanRandomLimited(benchmark::State& state) {
  const jp::Kind k = kind_of(state);
  const bool velocity_binds = state.range(1) == 1;
  struct Move {
    double theta, T;
    jp::Limits limits;
  };
  std::vector<Move> moves;
  std::mt19937_64 rng(20261215);
  auto log_uniform = [&](double lo, double hi) {
    return std::exp(std::uniform_real_distribution<double>(std::log(lo), std::log(hi))(rng));
  };
  for (int tries = 0; tries < 100000 && moves.size() < 2000; ++tries) {
    Move m{log_uniform(0.1, 20.0), 0.0, {log_uniform(0.5, 10.0), log_uniform(1.0, 50.0), log_uniform(5.0, 500.0)}};
    if (k == jp::Kind::kParabolic || k == jp::Kind::kTrapezoid) m.limits.jerk = jp::Limits::kNone;
    m.T = jp::minimum_duration(k, m.theta, m.limits).duration_s *
          (1.0 + std::uniform_real_distribution<double>(1e-9, 1.0)(rng));
    const jp::Plan p = jp::plan_move(k, m.theta, m.T, m.limits);
    if (((p.notes & jp::Plan::kVelocityBinds) != 0) == velocity_binds) moves.push_back(m);
  }
  if (moves.size() < 100) {
    state.SkipWithError("the velocity limit (almost) never binds for this kind");
    return;
  }
  time_each(state, moves, [&](const Move& m) { return jp::plan_move(k, m.theta, m.T, m.limits); });
  label(state, velocity_binds ? " (random v, a, j; velocity binds)" : " (random v, a, j; velocity free)");
}
BENCHMARK(BM_PlanRandomLimited)->ArgsProduct({{0, 1, 2, 3, 4, 5}, {0, 1}})->Unit(benchmark::kMillisecond);

// `optimal` with viscous friction: the same random limited moves on a motor with b·T/J drawn
// log-uniform in [0.1, 100] (range(0) = 1: unlimited moves instead), each call timed on its own.
void BM_PlanFriction(benchmark::State& state) {
  const bool limited = state.range(0) == 0;
  struct Move {
    double theta, T;
    jp::Limits limits;
    jp::Motor motor;
  };
  std::vector<Move> moves;
  std::mt19937_64 rng(20261217);
  auto log_uniform = [&](double lo, double hi) {
    return std::exp(std::uniform_real_distribution<double>(std::log(lo), std::log(hi))(rng));
  };
  for (int i = 0; i < 2000; ++i) {
    Move m{log_uniform(0.1, 20.0), 0.0, {}, {}};
    if (limited) m.limits = {log_uniform(0.5, 10.0), log_uniform(1.0, 50.0), log_uniform(5.0, 500.0)};
    m.T = limited ? jp::minimum_duration(jp::Kind::kOptimal, m.theta, m.limits).duration_s *
                        (1.0 + std::uniform_real_distribution<double>(1e-9, 1.0)(rng))
                  : log_uniform(0.05, 5.0);
    m.motor.inertia_kg_m2 = 1e-4;
    m.motor.resistance_ohm = 1.0;
    m.motor.torque_constant_nm_a = 0.1;
    m.motor.viscous_nm_s_rad = log_uniform(0.1, 100.0) * m.motor.inertia_kg_m2 / m.T;
    moves.push_back(m);
  }
  time_each(state, moves,
            [](const Move& m) { return jp::plan_move(jp::Kind::kOptimal, m.theta, m.T, m.limits, m.motor); });
  state.SetLabel(limited ? "optimal, b·T/J 0.1-100, random v, a, j" : "optimal, b·T/J 0.1-100, no limits");
}
BENCHMARK(BM_PlanFriction)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

// Plans from any state (from_state.hpp) on the random states: limits v 0.5-10, a 1-50,
// j 5-500; |v0| <= V, |a0| <= 0.9 A; targets within ±20 rad; end velocity 0 or random; T between
// 1 and 2 times the state's shortest duration (feasible ones only). range(0) = 1 keeps the states
// whose plan cruises at the velocity limit, 0 the others. Median and p99 of one plan.
struct FromStateCase {
  jp::MotionState start;
  jp::Target target;
  double T;
  jp::Limits limits;
};

// Up to 2000 of the random states for which `keep` holds (seed 20261224).
template <typename Keep>
std::vector<FromStateCase> from_state_cases(Keep&& keep) {
  std::vector<FromStateCase> cases;
  std::mt19937_64 rng(20261224);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  auto log_uniform = [&](double lo, double hi) { return std::exp(uniform(std::log(lo), std::log(hi))); };
  for (int tries = 0; tries < 20000 && cases.size() < 2000; ++tries) {
    FromStateCase c;
    c.limits = {log_uniform(0.5, 10.0), log_uniform(1.0, 50.0), log_uniform(5.0, 500.0)};
    c.start = {uniform(-1.0, 1.0) * c.limits.velocity, uniform(-0.9, 0.9) * c.limits.acceleration};
    c.target = {uniform(-20.0, 20.0), uniform(0, 1) < 0.5 ? 0.0 : uniform(-1.0, 1.0) * c.limits.velocity};
    c.T = jp::shortest_from_state(c.start, c.target, c.limits) * uniform(1.0 + 1e-9, 2.0);
    if (keep(c)) cases.push_back(c);
  }
  return cases;
}

void BM_PlanFromState(benchmark::State& state) {
  const bool cruising = state.range(0) == 1;
  using Case = FromStateCase;
  const std::vector<Case> cases = from_state_cases([&](const Case& c) {
    const jp::FromStatePlan p = jp::plan_from_state(c.start, c.target, c.T, c.limits);
    return p.result == jp::FromStateResult::kOk && p.velocity_binds == cruising;
  });
  time_each(state, cases, [&](const Case& c) { return jp::plan_from_state(c.start, c.target, c.T, c.limits); });
  // The copper against the s-curve (the time-optimal generators' double S) of the same duration
  // from the same state: its ∫α² over the plan's, median and least, where it has one.
  std::vector<double> ratio;
  for (const Case& c : cases) {
    const jp::FromStatePlan p = jp::plan_from_state(c.start, c.target, c.T, c.limits);
    const jp::FromStatePlan s = jp::plan_scurve_from_state(c.start, c.target, c.T, c.limits);
    if (s.result == jp::FromStateResult::kOk && p.brake_s == 0.0)
      ratio.push_back(s.profile.integral_acceleration_squared() / p.profile.integral_acceleration_squared());
  }
  std::sort(ratio.begin(), ratio.end());
  if (!ratio.empty()) {
    state.counters["scurve_copper_median"] = ratio[ratio.size() / 2];
    state.counters["scurve_copper_min"] = ratio.front();
    state.counters["scurve_compared"] = static_cast<double>(ratio.size());
  }
  state.SetLabel(cruising ? "from any state, cruising at V" : "from any state, velocity free");
}
BENCHMARK(BM_PlanFromState)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The s-curve from any state on the same states (plan_scurve_from_state): the reference above.
void BM_PlanSCurveFromState(benchmark::State& state) {
  using Case = FromStateCase;
  const std::vector<Case> cases = from_state_cases([](const Case& c) {
    return jp::plan_scurve_from_state(c.start, c.target, c.T, c.limits).result == jp::FromStateResult::kOk;
  });
  time_each(state, cases, [&](const Case& c) { return jp::plan_scurve_from_state(c.start, c.target, c.T, c.limits); });
  state.SetLabel("s-curve from any state");
}
BENCHMARK(BM_PlanSCurveFromState)->Unit(benchmark::kMillisecond);

// A velocity command's change (plan_velocity_change), at the duration jouled gives it
// (velocity_change_duration at half the acceleration limit), on the same random states: what the
// cycle runs when a command comes (the duration's own search included, Arg 1).
void BM_PlanVelocityChange(benchmark::State& state) {
  const bool with_duration = state.range(0) == 1;
  struct Case {
    jp::MotionState start;
    double v1, T;
    jp::Limits limits;
  };
  std::vector<Case> cases;
  std::mt19937_64 rng(20261224);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  auto log_uniform = [&](double lo, double hi) { return std::exp(uniform(std::log(lo), std::log(hi))); };
  for (int k = 0; k < 2000; ++k) {
    Case c;
    c.limits = {log_uniform(0.5, 10.0), log_uniform(1.0, 50.0), log_uniform(5.0, 500.0)};
    c.start = {uniform(-1.0, 1.0) * c.limits.velocity, uniform(-0.9, 0.9) * c.limits.acceleration};
    c.v1 = uniform(-1.0, 1.0) * c.limits.velocity;
    c.T = jp::velocity_change_duration(c.start, c.v1, 0.5 * c.limits.acceleration, c.limits);
    cases.push_back(c);
  }
  if (with_duration) {
    time_each(state, cases, [&](const Case& c) {
      const double T = jp::velocity_change_duration(c.start, c.v1, 0.5 * c.limits.acceleration, c.limits);
      return jp::plan_velocity_change(c.start, c.v1, T, c.limits);
    });
  } else {
    time_each(state, cases, [&](const Case& c) { return jp::plan_velocity_change(c.start, c.v1, c.T, c.limits); });
  }
  state.SetLabel(with_duration ? "velocity change with its duration" : "velocity change");
}
BENCHMARK(BM_PlanVelocityChange)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// A move through waypoints (waypoints.hpp) on seeded random ones (2, 4 or 8 of them, each
// interval 0.1-1 s, positions within ±10 rad, friction rate 0-10 /s, velocity 50 and acceleration
// 500 limits): the times given (Arg 1 = 0), or chosen (Arg 1 = 1), or given under a jerk limit of
// 20 000 rad/s³ too (Arg 1 = 2).
void BM_PlanWaypoints(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  const bool free_times = state.range(1) == 1, jerk = state.range(1) == 2;
  struct Case {
    std::vector<jp::Waypoint> w;
    double k;
  };
  std::vector<Case> cases;
  std::mt19937_64 rng(20261224);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  for (int n = 0; n < (free_times ? 100 : 2000); ++n) {
    Case c;
    double at = 0.0;
    for (std::size_t i = 0; i < count; ++i) c.w.push_back({at += uniform(0.1, 1.0), uniform(-10.0, 10.0)});
    c.k = uniform(0.0, 10.0);
    cases.push_back(c);
  }
  jp::Limits limits;
  limits.velocity = 50.0;
  limits.acceleration = 500.0;
  if (jerk) limits.jerk = 20000.0;
  time_each(state, cases, [&](const Case& c) {
    return free_times ? jp::plan_waypoints_free_times(c.w, c.k, limits).result
                      : jp::plan_waypoints(c.w, c.k, limits).result;
  });
  state.SetLabel(std::to_string(count) + (free_times ? " waypoints, times chosen"
                                          : jerk     ? " waypoints at their times, jerk-limited"
                                                     : " waypoints at their times"));
}
BENCHMARK(BM_PlanWaypoints)->ArgsProduct({{2, 4, 8}, {0, 1, 2}})->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
