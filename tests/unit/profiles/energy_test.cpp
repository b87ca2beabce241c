// SPDX-License-Identifier: Apache-2.0
// The energy model against an independent integration of the torque the profile needs.
#include "joule/profiles/energy.hpp"

#include <gtest/gtest.h>

#include "joule/profiles/plan.hpp"
#include "quadrature.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

using joule::testing::log_uniform;
using joule::testing::uniform;

TEST(Energy, closed_forms_match_the_integrated_torque_for_random_motors_and_moves) {
  std::mt19937_64 rng(joule::testing::test_seed("energy"));
  for (int i = 0; i < 300; ++i) {
    Motor m;
    m.inertia_kg_m2 = log_uniform(rng, 1e-5, 1e-2);
    m.resistance_ohm = log_uniform(rng, 0.1, 5);
    m.torque_constant_nm_a = log_uniform(rng, 0.02, 1);
    m.viscous_nm_s_rad = uniform(rng, 0, 1e-2);
    m.constant_torque_nm = uniform(rng, 0, 0.2);
    m.gear_ratio = log_uniform(rng, 1, 50);
    m.standby_power_w = uniform(rng, 0, 10);
    const Kind kind = kAllKinds[static_cast<std::size_t>(i) % kAllKinds.size()];
    const double theta = uniform(rng, -5, 5), T = log_uniform(rng, 0.2, 5);
    const Profile p = plan_move(kind, theta, T).profile;
    const double sign = theta > 0 ? 1.0 : -1.0, n = m.gear_ratio, K = m.torque_constant_nm_a;
    auto current = [&](double t) {
      const State s = p.at(t);
      return (m.inertia_kg_m2 * n * s.acceleration + m.viscous_nm_s_rad * n * s.velocity +
              m.constant_torque_nm * sign) /
             K;
    };
    auto power = [&](double t) {
      return m.resistance_ohm * current(t) * current(t) + K * current(t) * n * p.at(t).velocity;
    };
    const Energy e = energy(p, m);
    const double scale = 1e-12 * (e.copper_j + std::abs(e.mechanical_j));  // tolerance of the quadrature
    const double copper =
        joule::testing::integrate([&](double t) { return m.resistance_ohm * current(t) * current(t); }, 0, T, scale);
    const double mech =
        joule::testing::integrate([&](double t) { return K * current(t) * n * p.at(t).velocity; }, 0, T, scale);
    const double noregen = joule::testing::integrate([&](double t) { return std::max(0.0, power(t)); }, 0, T, scale);
    SCOPED_TRACE(std::string(to_string(kind)) + " case " + std::to_string(i));
    EXPECT_NEAR(e.copper_j, copper, 1e-8 * copper + 1e-15);
    EXPECT_NEAR(e.mechanical_j, mech, 1e-8 * std::abs(mech) + 1e-12);
    EXPECT_NEAR(e.electrical_j, copper + mech, 1e-8 * (copper + std::abs(mech)) + 1e-12);
    EXPECT_NEAR(e.electrical_noregen_j, noregen, 1e-7 * noregen + 1e-12);
    EXPECT_GE(e.electrical_noregen_j, e.electrical_j * (1 - 1e-12));
    EXPECT_DOUBLE_EQ(e.standby_j, m.standby_power_w * T);
  }
}

TEST(Energy, the_paper_model_is_m_r_j2_theta2_over_k2_t3) {
  Motor m;
  m.inertia_kg_m2 = 3e-4;
  m.resistance_ohm = 2.0;
  m.torque_constant_nm_a = 0.2;
  const Profile p = make_profile(Kind::kTrapezoid, {1.0 / 3, 0, 1}, 4.0, 2.0);
  const double expected = 13.5 * 2.0 * 9e-8 * 16.0 / (0.04 * 8.0);
  EXPECT_NEAR(paper_copper_j(p, m), expected, 1e-15);
  EXPECT_NEAR(energy(p, m).copper_j, expected, 1e-15);
  EXPECT_DOUBLE_EQ(energy(p, m).mechanical_j, 0.0);  // no friction: the kinetic energy comes back
}

TEST(Energy, without_regeneration_braking_energy_is_lost) {
  Motor m;
  m.inertia_kg_m2 = 1e-3;
  m.resistance_ohm = 0.05;
  m.torque_constant_nm_a = 0.5;
  const Profile p = make_profile(Kind::kTrapezoid, {0.25, 0, 1}, 20.0, 1.0);
  const Energy e = energy(p, m);
  EXPECT_NEAR(e.electrical_j, e.copper_j, 1e-12);
  // Kinetic energy at the peak is ½ J ω²; without regeneration the acceleration's share of it,
  // less what the deceleration's copper loss consumes, is not recovered.
  EXPECT_GT(e.electrical_noregen_j, e.electrical_j + 0.1 * 0.5 * 1e-3 * std::pow(p.peak_velocity(), 2));
}

TEST(Energy, a_zero_move_costs_only_standby) {
  Motor m;
  m.inertia_kg_m2 = 1e-3;
  m.resistance_ohm = 1;
  m.torque_constant_nm_a = 0.1;
  m.constant_torque_nm = 0.3;
  m.standby_power_w = 4;
  const Energy e = energy(make_profile(Kind::kSCurve, {0.05, 0.3, 1}, 0.0, 2.0), m);
  EXPECT_EQ(e.copper_j, 0.0);
  EXPECT_EQ(e.electrical_noregen_j, 0.0);
  EXPECT_DOUBLE_EQ(e.total_j(), 8.0);
}

}  // namespace
}  // namespace joule::profiles
