// SPDX-License-Identifier: Apache-2.0
// The battery objective (issue 29): what the supply gives, ∫ max(P, 0)/η_m + η_r·min(P, 0) dt,
// over seeded random moves, motors and efficiencies: every kind's battery timing costs the
// battery no more than its copper timing, the duration found is the least total, and at ideal
// efficiencies `optimal` is the exact optimum of copper plus friction work.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/optimal.hpp"
#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;

Motor random_motor(std::mt19937_64& rng) {
  Motor m;
  m.inertia_kg_m2 = log_uniform(rng, 1e-5, 1e-3);
  m.resistance_ohm = log_uniform(rng, 0.1, 5.0);
  m.torque_constant_nm_a = log_uniform(rng, 0.02, 0.5);
  m.viscous_nm_s_rad = uniform(rng, 0.0, 1.0) < 0.3 ? 0.0 : log_uniform(rng, 1e-6, 1e-3);
  m.constant_torque_nm = uniform(rng, 0.0, 1.0) < 0.3 ? 0.0 : log_uniform(rng, 1e-4, 0.05);
  m.standby_power_w = log_uniform(rng, 0.05, 5.0);
  return m;
}

TEST(Battery, the_supply_energy_counts_motoring_at_its_efficiency_and_braking_at_the_regeneration) {
  Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.viscous_nm_s_rad = 1e-4;
  const Profile p = plan_move(Kind::kTrapezoid, 20.0, 0.5).profile;
  const Energy ideal = energy(p, m);
  EXPECT_NEAR(ideal.battery_j, ideal.electrical_j, 1e-12 * ideal.electrical_j);
  m.regen_efficiency = 0.0;
  m.motoring_efficiency = 0.8;
  const Energy lossy = energy(p, m);
  EXPECT_NEAR(lossy.battery_j, lossy.electrical_noregen_j / 0.8, 1e-12 * lossy.battery_j);
  m.regen_efficiency = 0.5;
  const Energy half = energy(p, m);
  const double braking = half.electrical_j - half.electrical_noregen_j;  // what braking gives back, <= 0
  ASSERT_LT(braking, 0.0);
  EXPECT_NEAR(half.battery_j, half.electrical_noregen_j / 0.8 + 0.5 * braking, 1e-12 * half.battery_j);
  m.objective = Objective::kBattery;
  EXPECT_DOUBLE_EQ(objective_j(half, m), half.battery_j + half.standby_j);
  m.regen_efficiency = 1.5;
  EXPECT_NE(m.validate().find("regen_efficiency"), std::string::npos);
  m.regen_efficiency = 0.5;
  m.motoring_efficiency = 0.0;
  EXPECT_NE(m.validate().find("motoring_efficiency"), std::string::npos);
}

// At every kind, the timing chosen for the battery costs the battery no more than the one chosen
// for the copper (the same move, motor and limits); the savings are printed.
TEST(Battery, every_kinds_battery_timing_costs_the_battery_no_more_than_its_copper_timing) {
  const std::uint64_t seed = joule::testing::test_seed("battery_timing");
  std::mt19937_64 rng(seed);
  const Kind kinds[] = {Kind::kOptimal, Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve};
  double best_saving[5] = {0, 0, 0, 0, 0};
  int planned = 0;
  for (int n = 0; n < 200; ++n) {
    Motor m = random_motor(rng);
    m.regen_efficiency = std::array{0.0, 0.5, 1.0}[static_cast<std::size_t>(n % 3)];
    m.motoring_efficiency = uniform(rng, 0.7, 1.0);
    const double theta = (n % 2 == 0 ? 1.0 : -1.0) * log_uniform(rng, 0.2, 30.0), T = log_uniform(rng, 0.1, 3.0);
    Limits lim;
    if (n % 4 == 0) lim.jerk = log_uniform(rng, 1e3, 1e6);
    for (std::size_t k = 0; k < std::size(kinds); ++k) {
      Motor copper = m;
      copper.objective = Objective::kCopper;
      Motor battery = m;
      battery.objective = Objective::kBattery;
      Plan a, b;
      try {
        a = plan_move(kinds[k], theta, T, lim, copper);
        b = plan_move(kinds[k], theta, T, lim, battery);
      } catch (const InfeasibleMove&) {
        continue;  // the jerk limit: the same for either objective
      }
      SCOPED_TRACE(::testing::Message() << "seed " << seed << " move " << n << " kind " << to_string(kinds[k]) << ": "
                                        << theta << " rad in " << T << " s, eta_r " << m.regen_efficiency);
      const double ea = energy(a.profile, battery).battery_j, eb = energy(b.profile, battery).battery_j;
      ASSERT_TRUE(std::isfinite(eb));
      EXPECT_LE(eb, ea + 1e-9 * std::abs(ea) + 1e-15);
      EXPECT_NE(b.notes & Plan::kBatteryObjective, 0U);
      EXPECT_NEAR(b.profile.theta(), theta, 1e-9 * std::abs(theta));
      EXPECT_NEAR(b.profile.duration(), T, 1e-12 * T);
      if (ea > 0.0) best_saving[k] = std::max(best_saving[k], 1.0 - eb / ea);
      ++planned;
    }
  }
  std::printf("%d plans; the most the battery timing saved over the copper timing:", planned);
  for (std::size_t k = 0; k < std::size(kinds); ++k)
    std::printf(" %s %.1f %%", std::string(to_string(kinds[k])).c_str(), 100.0 * best_saving[k]);
  std::printf("\n");
  EXPECT_GT(planned, 700);
  EXPECT_GT(best_saving[1], 0.01) << "without regeneration a trapezoid's best timing is another one";
}

// With ideal efficiencies the supply pays copper plus friction work: `optimal` is the exact
// optimum of that (the friction family at b² + bK²/r), so no kind's battery plan beats it, where
// that family's rate κ = b_eff·T/J is within its cap (kMaxRate; beyond it the move is nearly all
// cruise and the trapezoid comes within 1e-4 of it).
TEST(Battery, at_ideal_efficiencies_optimal_is_the_least_copper_plus_friction_work) {
  const std::uint64_t seed = joule::testing::test_seed("battery_ideal");
  std::mt19937_64 rng(seed);
  int capped = 0;
  for (int n = 0; n < 200; ++n) {
    Motor m = random_motor(rng);
    m.objective = Objective::kBattery;
    const double theta = log_uniform(rng, 0.2, 30.0), T = log_uniform(rng, 0.1, 3.0);
    const double b = m.viscous_nm_s_rad, K = m.torque_constant_nm_a;
    const double b_eff = std::sqrt(b * b + b * K * K / m.resistance_ohm);
    if (b_eff * T / m.inertia_kg_m2 > kMaxRate) {
      ++capped;
      continue;
    }
    const Plan best = plan_move(Kind::kOptimal, theta, T, {}, m);
    EXPECT_EQ(best.notes & Plan::kBatteryShapeInFamily, 0U);
    const double e = energy(best.profile, m).battery_j;
    Motor copper = m;
    copper.objective = Objective::kCopper;
    const double e_copper = energy(plan_move(Kind::kOptimal, theta, T, {}, copper).profile, m).battery_j;
    EXPECT_LE(e, e_copper * (1 + 1e-9)) << n;
    for (Kind k : {Kind::kTrapezoid, Kind::kQuadraticSpline, Kind::kSCurve, Kind::kAsCurve, Kind::kParabolic}) {
      EXPECT_LE(e, energy(plan_move(k, theta, T, {}, m).profile, m).battery_j * (1 + 1e-9)) << n << to_string(k);
    }
  }
  std::printf("%d of 200 beyond the family's rate cap\n", capped);
  EXPECT_LT(capped, 100);
}

// The duration found for the battery is the least battery-plus-standby energy: no nearby duration
// costs less. For optimal the duration is searched on its families' shapes and the battery's own
// shape refined at the one found: a nearby duration's refined shape may then cost a little less
// (under 0.5 %; the worst is printed).
TEST(Battery, the_energy_optimal_duration_minimises_the_battery_energy_plus_standby) {
  const std::uint64_t seed = joule::testing::test_seed("battery_duration");
  std::mt19937_64 rng(seed);
  double worst_refined = 0.0;
  for (int n = 0; n < 30; ++n) {
    Motor m = random_motor(rng);
    m.objective = Objective::kBattery;
    m.regen_efficiency = std::array{0.0, 0.5, 1.0}[static_cast<std::size_t>(n % 3)];
    m.motoring_efficiency = uniform(rng, 0.7, 1.0);
    const Kind kind = n % 2 == 0 ? Kind::kOptimal : Kind::kTrapezoid;
    const double theta = log_uniform(rng, 0.2, 30.0);
    const DurationPlan d = optimize_duration(kind, theta, {}, m);
    const double T = d.plan.profile.duration();
    const double at = objective_j(d.energy, m);
    for (double f : {0.97, 1.03}) {
      const double other = objective_j(energy(plan_move(kind, theta, f * T, {}, m).profile, m), m);
      const bool refined = (d.plan.notes & Plan::kBatteryRefined) != 0;
      if (refined) worst_refined = std::max(worst_refined, at / other - 1.0);
      EXPECT_LE(at, other * (1 + (refined ? 5e-3 : 1e-7))) << n << " at " << f << " T = " << T;
    }
  }
  std::printf("a nearby duration's refined shape cost at most %.3f %% less\n", worst_refined * 100);
}

}  // namespace
}  // namespace joule::profiles
