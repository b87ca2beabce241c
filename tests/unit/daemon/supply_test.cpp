// SPDX-License-Identifier: Apache-2.0
// A shared supply (config dc_buses): the meter's sum per period, drawn, returned or burnt, and
// its busy periods with their moves; Machine metering two buses' axes on one supply; the
// planner's prediction of the summed power against the axes' own energies.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <limits>
#include <vector>

#include "joule/daemon/supply_meter.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

TEST(SupplyMeter, each_period_the_axes_sum_is_drawn_returned_or_burnt_and_a_busy_period_is_a_window) {
  SupplyMeter m(1, 0.5, 0.8, false);
  SupplyWindow w;
  const std::uint32_t moves[] = {7, 0, 7, 9};
  m.add(3.0, 0.1);
  m.add(-1.0, 0.1);
  EXPECT_FALSE(m.settle(true, moves, 2, 0.002, w));  // before the window: counted in the totals only
  m.add(1.0, 0.0);
  m.add(-3.0, 0.0);
  EXPECT_FALSE(m.settle(true, moves, 4, 0.002, w));
  m.add(2.0, 0.0);
  ASSERT_TRUE(m.settle(false, moves, 0, 0.002, w));
  EXPECT_EQ(w.supply, 1);
  ASSERT_EQ(w.move_count, 2);
  EXPECT_EQ(w.moves[0], 7U);
  EXPECT_EQ(w.moves[1], 9U);
  EXPECT_DOUBLE_EQ(w.sums.drawn_j, 2.0);
  EXPECT_DOUBLE_EQ(w.sums.returned_j, 1.0);
  EXPECT_DOUBLE_EQ(w.sums.battery_j, 2.0 / 0.8 - 1.0);
  EXPECT_DOUBLE_EQ(w.duration_s, 0.004);
  EXPECT_DOUBLE_EQ(m.totals().drawn_j, 4.0);
  EXPECT_NEAR(m.totals().uncertainty_j, 0.2 / 0.8, 1e-15);
  SupplyMeter burnt(0, 1.0, 1.0, true);
  burnt.add(-2.0, 0.0);
  (void)burnt.settle(false, nullptr, 0, 0.002, w);
  EXPECT_DOUBLE_EQ(burnt.totals().burnt_j, 2.0);
  EXPECT_DOUBLE_EQ(burnt.totals().battery_j, 0.0);
  burnt.add(std::numeric_limits<double>::quiet_NaN(), 0.0);  // a sample that is not a number is skipped
  (void)burnt.settle(false, nullptr, 0, 0.002, w);
  EXPECT_DOUBLE_EQ(burnt.totals().battery_j, 0.0);
}

// The supply's prediction: alone on it, an axis costs its own battery energy; two axes braking
// while the other accelerates share it; one that waits and then runs its move is at rest before.
TEST(SupplyEnergy, the_summed_power_of_the_axes_on_one_supply) {
  profiles::Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  m.regen_efficiency = 0.5;
  m.motoring_efficiency = 0.9;
  const profiles::Profile p = profiles::plan_move(profiles::Kind::kSCurve, 12.0, 0.6).profile;
  const profiles::Supply own{0.5, 0.9, false};
  const profiles::SupplyAxis one[] = {{&p, &m}};
  const profiles::SupplyEnergy alone = profiles::supply_energy(one, own, 0.6);
  EXPECT_NEAR(alone.battery_j, profiles::energy(p, m).battery_j, 1e-6 * alone.battery_j);
  EXPECT_NEAR(alone.axes_battery_j, profiles::energy(p, m).battery_j, 1e-12);
  // Late by half the move, in a window of 1.5 moves: lift's braking is turn's acceleration.
  const profiles::Profile first = p.within(0.0, 0.9), second = p.within(0.3, 0.9);
  ASSERT_GT(second.duration(), 0.0);
  EXPECT_EQ(second.at(0.2).position, 0.0);
  EXPECT_NEAR(second.at(0.6).velocity, p.at(0.3).velocity, 1e-12);
  EXPECT_NEAR(second.integral_acceleration_squared(), p.integral_acceleration_squared(), 1e-9);
  const profiles::SupplyAxis both[] = {{&first, &m}, {&second, &m}};
  const profiles::SupplyEnergy shared = profiles::supply_energy(both, own, 0.9);
  EXPECT_LT(shared.battery_j, 0.97 * shared.axes_battery_j);
  const profiles::SupplyEnergy burnt = profiles::supply_energy(both, {0.0, 0.9, true}, 0.9);
  EXPECT_GT(burnt.burnt_j, 0.0);
  EXPECT_EQ(burnt.returned_j, 0.0);
  EXPECT_GT(burnt.battery_j, shared.battery_j);
  // within() refuses what does not fit.
  EXPECT_EQ(p.within(0.1, 0.6).duration(), 0.0);
  EXPECT_EQ(p.within(-0.1, 0.9).duration(), 0.0);
}

// The example robot (config/sim.yaml) on one battery without regeneration (a brake resistor):
// both wheels and the lift, battery-optimal. Over every pairing of each axis's candidates (its
// plan over the whole move, or over 50-90 % of it starting early, in the middle or late), none
// costs the supply 0.1 % less than all three starting together: making room for one axis's
// braking to feed another's acceleration shortens moves, which costs more than the braking it
// shares. (What jouled's stagger search finds too.)
TEST(SupplyEnergy, staggered_starts_within_the_move_do_not_beat_starting_together_on_the_example_robot) {
  profiles::Motor wheel;
  wheel.inertia_kg_m2 = 3.0e-4;
  wheel.resistance_ohm = 0.6;
  wheel.torque_constant_nm_a = 0.2;
  wheel.viscous_nm_s_rad = 4.0e-5;
  wheel.gear_ratio = 30;
  profiles::Motor lift = wheel;
  lift.inertia_kg_m2 = 1.2e-4;
  lift.resistance_ohm = 0.9;
  lift.torque_constant_nm_a = 0.11;
  lift.viscous_nm_s_rad = 2.0e-5;
  lift.gear_ratio = 50;
  for (profiles::Motor* m : {&wheel, &lift}) {
    m->objective = profiles::Objective::kBattery;
    m->regen_efficiency = 0.0;
    m->motoring_efficiency = 0.9;
  }
  const profiles::Supply battery{0.0, 0.9, true};
  profiles::Limits wl, ll;
  wl.velocity = 6.0;
  wl.acceleration = 4.0;
  ll.velocity = 0.5;
  ll.acceleration = 2.0;
  const double T = 3.0;
  // The base drives 4 rad of wheel (both wheels the same: they move together), the lift 1 rad.
  const std::array<profiles::AxisMove, 2> axes{profiles::AxisMove{profiles::Kind::kOptimal, 4.0, wl, wheel},
                                               profiles::AxisMove{profiles::Kind::kOptimal, 1.0, ll, lift}};
  std::array<std::vector<profiles::Profile>, 2> options;
  for (std::size_t k = 0; k < 2; ++k) {
    for (const double share : {1.0, 0.9, 0.8, 0.7, 0.6, 0.5}) {
      profiles::Profile p;
      try {
        p = profiles::plan_axes(std::span(&axes[k], 1), share * T).plans.front().profile;
      } catch (const std::exception&) {
        continue;
      }
      for (const double at : {0.0, 0.5, 1.0}) {
        const profiles::Profile q = p.within(at * (T - p.duration()), T);
        if (q.duration() > 0.0) options[k].push_back(q);
        if (share == 1.0) break;
      }
    }
    ASSERT_GT(options[k].size(), 6U) << k;
  }
  auto cost = [&](const profiles::Profile& base, const profiles::Profile& up) {
    const profiles::SupplyAxis x[] = {{&base, &wheel}, {&base, &wheel}, {&up, &lift}};
    return profiles::supply_energy(x, battery, T, 300).battery_j;
  };
  const double together = cost(options[0][0], options[1][0]);
  double best = together;
  for (const auto& base : options[0]) {
    for (const auto& up : options[1]) best = std::min(best, cost(base, up));
  }
  std::printf(
      "the example robot on one battery: %.4f J starting together, %.4f J the best staggered (%.2f %% less), "
      "over %zu x %zu candidates\n",
      together, best, (1 - best / together) * 100, options[0].size(), options[1].size());
  EXPECT_GT(best, together * (1.0 - 1e-3));
}

}  // namespace
}  // namespace joule::daemon
