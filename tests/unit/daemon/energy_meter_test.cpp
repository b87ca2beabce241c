// SPDX-License-Identifier: Apache-2.0
// The energy meter on synthetic feedback whose integrals are known in closed form: a line of
// current inside each period, with and without the period's mean, the encoder's wrap at 32 bits,
// lost samples, non-finite currents, the sample delay, and bounds that hold the quantisation.
#include "joule/daemon/energy_meter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>

#include "seed.hpp"

namespace joule::daemon {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

EnergyMeterSetup setup() {
  EnergyMeterSetup s;
  s.resistance_ohm = 2.0;
  s.torque_constant_nm_a = 0.1;
  s.radians_per_increment = 2.0 * std::numbers::pi / 4096.0;
  s.current_resolution_a = 0.003;
  s.period_s = 0.002;
  return s;
}

TEST(EnergyMeter, a_line_of_current_over_exact_increments_is_integrated_exactly) {
  EnergyMeter m(setup());
  EXPECT_EQ(m.sample(1000, 1.0, kNaN, 1).intervals, 0U);     // the first sample opens the first interval
  const EnergySums e = m.sample(1000 + 4096, 3.0, kNaN, 1);  // one turn while the current ramps 1 → 3 A
  EXPECT_EQ(e.intervals, 1U);
  EXPECT_NEAR(e.copper_j, 2.0 * 0.002 * (1 + 3 + 9) / 3.0, 1e-15);       // r·h·(a² + ab + b²)/3
  EXPECT_NEAR(e.mechanical_j, 0.1 * 2.0 * 2 * std::numbers::pi, 1e-12);  // K·(a + b)/2·Δθ
  EXPECT_NEAR(e.electrical_j, e.copper_j + e.mechanical_j, 1e-15);
  EXPECT_NEAR(e.electrical_noregen_j, e.electrical_j, 1e-15);  // the power never reverses here
}

TEST(EnergyMeter, the_period_mean_places_a_step_at_the_sync) {
  EnergyMeter m(setup());
  m.sample(0, 0.0, kNaN, 1);
  // The current stepped to 2 A at the SYNC and fell linearly to 1 A: mean 1.5 A, end 1 A.
  const EnergySums e = m.sample(100, 1.0, 1.5, 1);
  EXPECT_NEAR(e.copper_j, 2.0 * 0.002 * (4 + 2 + 1) / 3.0, 1e-15);  // the line 2 → 1 A
  EXPECT_NEAR(e.mechanical_j, 0.1 * 1.5 * 100 * setup().radians_per_increment, 1e-15);
  // The samples alone read a line 0 → 1 A, a third of the copper and too little work.
  EnergyMeter blind(setup());
  blind.sample(0, 0.0, kNaN, 1);
  const EnergySums b = blind.sample(100, 1.0, kNaN, 1, 2.0);
  EXPECT_LT(b.copper_j, e.copper_j / 2);
  // The step it cannot see is in its bound (hidden current 2 A).
  EXPECT_GE(b.copper_j + b.copper_uncertainty_j, e.copper_j);
  EXPECT_GE(b.mechanical_j + b.mechanical_uncertainty_j, e.mechanical_j);
}

TEST(EnergyMeter, positions_wrap_at_32_bits_without_a_jump) {
  EnergyMeter m(setup());
  m.sample(std::numeric_limits<std::int32_t>::max() - 10, 1.0, kNaN, 1);
  const EnergySums e = m.sample(std::numeric_limits<std::int32_t>::min() + 9, 1.0, kNaN, 1);  // 20 increments on
  EXPECT_NEAR(e.mechanical_j, 0.1 * 1.0 * 20 * setup().radians_per_increment, 1e-15);
}

TEST(EnergyMeter, a_lost_sample_widens_the_interval_and_a_bad_current_is_skipped) {
  EnergyMeter m(setup());
  m.sample(0, 1.0, kNaN, 1);
  EXPECT_EQ(m.sample(50, kNaN, kNaN, 1).intervals, 0U);
  EXPECT_EQ(m.sample(50, std::numeric_limits<double>::infinity(), kNaN, 1).intervals, 0U);
  const EnergySums e = m.sample(300, 1.0, 1.0, 3);  // three periods: a mean of one period does not apply
  EXPECT_NEAR(e.copper_j, 2.0 * 0.006 * 1.0, 1e-15);
  EXPECT_TRUE(std::isfinite(e.copper_uncertainty_j));
  EXPECT_EQ(e.intervals, 1U);
  EXPECT_EQ(e.periods, 3U);  // the record's feedback_periods: more than its samples
  m.restart();
  EXPECT_EQ(m.sample(-5000, 1.0, kNaN, 1).intervals, 0U);  // a new origin: no interval across it
}

// The SYNC count says two periods; the encoder says whether they were (an answer lost) or the
// answer only came a period late (one period of motion).
TEST(EnergyMeter, while_the_axis_moves_the_encoder_tells_a_late_answer_from_a_lost_one) {
  EnergyMeter m(setup());
  m.sample(0, 1.0, kNaN, 1);
  m.sample(100, 1.0, kNaN, 1);  // 100 increments a period
  const EnergySums late = m.sample(200, 1.0, kNaN, 2);
  EXPECT_EQ(late.periods, 1U);
  EXPECT_NEAR(late.copper_j, 2.0 * 0.002 * 1.0, 1e-15);  // r·h·i²: one period
  const EnergySums lost = m.sample(400, 1.0, kNaN, 2);
  EXPECT_EQ(lost.periods, 2U);
  EXPECT_NEAR(lost.copper_j, 2.0 * 0.004 * 1.0, 1e-15);
  // At rest the encoder cannot tell: the SYNC count stands.
  EnergyMeter still(setup());
  still.sample(0, 0.1, kNaN, 1);
  still.sample(2, 0.1, kNaN, 1);
  EXPECT_EQ(still.sample(4, 0.1, kNaN, 3).periods, 3U);
}

TEST(EnergyMeter, a_sample_taken_before_the_sync_is_moved_to_it) {
  EnergyMeterSetup s = setup();
  s.current_delay_s = 0.001;  // half a period
  EnergyMeter m(s);
  m.sample(0, 0.0, kNaN, 1);
  const EnergySums e = m.sample(0, 1.0, kNaN, 1);  // the current rises 1 A per period: 1.5 A at the SYNC
  EXPECT_NEAR(e.copper_j, 2.0 * 0.002 * 2.25 / 3.0, 1e-15);
}

TEST(EnergyMeter, the_bound_holds_the_quantisation_of_random_currents) {
  const std::uint64_t seed = joule::testing::test_seed("energy_meter_quantisation");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> current(-5.0, 5.0);
  std::uniform_int_distribution<int> step(-400, 400);
  const EnergyMeterSetup s = setup();
  for (int run = 0; run < 200; ++run) {
    EnergyMeter m(s);
    // A current that is a line inside every period (random levels), quantised to 3 mA as the
    // drive reports it; the position moves by exact increments.
    double a = current(rng), truth_copper = 0.0, truth_mech = 0.0;
    std::int32_t pos = 0;
    EnergySums sum;
    m.sample(pos, std::round(a / 0.003) * 0.003, kNaN, 1);
    for (int k = 0; k < 100; ++k) {
      const double b = current(rng);
      const int d = step(rng);
      pos += d;
      truth_copper += s.resistance_ohm * s.period_s * (a * a + a * b + b * b) / 3.0;
      truth_mech += s.torque_constant_nm_a * 0.5 * (a + b) * d * s.radians_per_increment;
      sum.add(m.sample(pos, std::round(b / 0.003) * 0.003, kNaN, 1));
      a = b;
    }
    ASSERT_LE(std::abs(sum.copper_j - truth_copper), sum.copper_uncertainty_j) << "seed " << seed << " run " << run;
    ASSERT_LE(std::abs(sum.mechanical_j - truth_mech), sum.mechanical_uncertainty_j + m.boundary_uncertainty_j())
        << "seed " << seed << " run " << run;
  }
}

}  // namespace
}  // namespace joule::daemon
