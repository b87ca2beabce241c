// Sampling (ns per sample) and energy-optimal timing (µs per call) for every kind.
// Run: build/benchmarks/profiles_bench
#include <benchmark/benchmark.h>

#include "joule/profiles/plan.hpp"

namespace jp = joule::profiles;

namespace {

constexpr std::array kKinds{jp::Kind::kParabolic, jp::Kind::kTrapezoid, jp::Kind::kQuadraticSpline,
                            jp::Kind::kSCurve,    jp::Kind::kAsCurve,   jp::Kind::kOptimal};

jp::Kind kind_of(const benchmark::State& state) { return kKinds[static_cast<std::size_t>(state.range(0))]; }

void label(benchmark::State& state, const char* extra = "") {
  state.SetLabel(std::string(jp::to_string(kind_of(state))) + extra);
}

void BM_Sample(benchmark::State& state) {
  const jp::Limits limits{jp::Limits::kNone, jp::Limits::kNone, kind_of(state) == jp::Kind::kOptimal ? 200.0 : jp::Limits::kNone};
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

}  // namespace

BENCHMARK_MAIN();
