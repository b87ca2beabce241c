// SPDX-License-Identifier: Apache-2.0
// The virtual drive's motor against analytic solutions and its own energy balance.
#include "joule/vdrive/motor_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "seed.hpp"

namespace joule::vdrive {
namespace {

TEST(MotorModel, constant_torque_from_rest_is_the_parabola_of_newton) {
  MotorParameters p;
  p.inertia_kg_m2 = 1e-4;
  p.torque_constant_nm_a = 0.1;
  MotorModel m(p);
  for (int k = 0; k < 100; ++k) m.step(2.0, 1e-3);  // 0.2 N m on 1e-4 kg m²: 2000 rad/s²
  EXPECT_NEAR(m.velocity_rad_s(), 200.0, 1e-9);
  EXPECT_NEAR(m.position_rad(), 10.0, 1e-9);
  EXPECT_NEAR(m.energy().mechanical_j, m.kinetic_j(), 1e-9);
}

TEST(MotorModel, viscous_friction_gives_the_exponential_approach) {
  MotorParameters p;
  p.inertia_kg_m2 = 2e-4;
  p.torque_constant_nm_a = 0.1;
  p.viscous_nm_s_rad = 1e-3;
  MotorModel m(p);
  for (int k = 0; k < 500; ++k) m.step(1.0, 1e-3);
  const double w_inf = 0.1 / 1e-3, tau = 2e-4 / 1e-3;
  EXPECT_NEAR(m.velocity_rad_s(), w_inf * (1.0 - std::exp(-0.5 / tau)), 1e-9);
  EXPECT_NEAR(m.position_rad(), w_inf * (0.5 - tau * (1.0 - std::exp(-0.5 / tau))), 1e-9);
}

TEST(MotorModel, coulomb_friction_holds_a_small_torque_still) {
  MotorParameters p;
  p.coulomb_nm = 0.05;
  p.torque_constant_nm_a = 0.1;
  MotorModel m(p);
  for (int k = 0; k < 100; ++k) m.step(0.4, 1e-3);  // 0.04 N m < 0.05 N m
  EXPECT_EQ(m.velocity_rad_s(), 0.0);
  EXPECT_EQ(m.position_rad(), 0.0);
  EXPECT_NEAR(m.energy().copper_j, 1.0 * 0.16 * 0.1, 1e-12);
  EXPECT_EQ(m.energy().mechanical_j, 0.0);
  // Above it the motor moves, and friction brings it back to rest without reversing.
  for (int k = 0; k < 100; ++k) m.step(2.0, 1e-3);
  EXPECT_GT(m.velocity_rad_s(), 0.0);
  for (int k = 0; k < 5000; ++k) m.step(0.0, 1e-3);
  EXPECT_EQ(m.velocity_rad_s(), 0.0);
}

TEST(MotorModel, the_current_limit_clamps) {
  MotorParameters p;
  p.current_limit_a = 3.0;
  MotorModel m(p);
  m.step(10.0, 1e-3);
  EXPECT_EQ(m.current_a(), 3.0);
  m.step(-10.0, 1e-3);
  EXPECT_EQ(m.current_a(), -3.0);
}

TEST(MotorModel, energy_balances_to_rounding_for_random_currents_friction_and_load) {
  std::mt19937_64 rng(joule::testing::test_seed("motor_energy"));
  for (int run = 0; run < 50; ++run) {
    MotorParameters p;
    p.inertia_kg_m2 = joule::testing::log_uniform(rng, 1e-5, 1e-2);
    p.resistance_ohm = joule::testing::log_uniform(rng, 0.1, 5);
    p.torque_constant_nm_a = joule::testing::log_uniform(rng, 0.02, 1);
    p.viscous_nm_s_rad = joule::testing::uniform(rng, 0, 1) < 0.5 ? 0 : joule::testing::log_uniform(rng, 1e-5, 1e-2);
    p.coulomb_nm = joule::testing::uniform(rng, 0, 1) < 0.5 ? 0 : joule::testing::log_uniform(rng, 1e-3, 0.1);
    p.load_nm = joule::testing::uniform(rng, -0.05, 0.05);
    MotorModel m(p);
    double i = 0;
    for (int k = 0; k < 2000; ++k) {
      if (k % 50 == 0) i = joule::testing::uniform(rng, -5, 5);
      m.step(i, 2.5e-4);
    }
    const MotorEnergy& e = m.energy();
    const double scale = e.copper_j + std::abs(e.mechanical_j) + 1e-12;
    SCOPED_TRACE(run);
    EXPECT_NEAR(e.electrical_j, e.copper_j + e.mechanical_j, 1e-9 * scale);
    EXPECT_NEAR(e.mechanical_j, m.kinetic_j() + e.viscous_j + e.coulomb_j + e.load_j, 1e-6 * scale);
    EXPECT_GE(e.electrical_noregen_j, e.electrical_j - 1e-12 * scale);
    EXPECT_GE(e.coulomb_j, 0.0);
    EXPECT_GE(e.viscous_j, 0.0);
  }
}

}  // namespace
}  // namespace joule::vdrive
