// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/units.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace joule::drives {
namespace {

TEST(DriveUnits, one_axis_turn_through_a_gear_is_gear_times_encoder_increments) {
  DriveUnits u;
  u.increments_per_revolution = 10000;
  u.gear_ratio = 5;
  std::int32_t inc = 0;
  ASSERT_TRUE(u.position_to_drive(2 * std::numbers::pi, inc));
  EXPECT_EQ(inc, 50000);
  ASSERT_TRUE(u.position_to_drive(-std::numbers::pi / 2, inc));
  EXPECT_EQ(inc, -12500);
  EXPECT_NEAR(u.position_from_drive(50000), 2 * std::numbers::pi, 1e-12);
  ASSERT_TRUE(u.velocity_to_drive(std::numbers::pi, inc));
  EXPECT_EQ(inc, 25000);
  u.velocity_factor = 0.1;  // drive velocity in 10 inc/s
  ASSERT_TRUE(u.velocity_to_drive(std::numbers::pi, inc));
  EXPECT_EQ(inc, 2500);
  EXPECT_NEAR(u.velocity_from_drive(2500), std::numbers::pi, 1e-12);
}

TEST(DriveUnits, currents_and_torques_are_per_mille_of_rated) {
  DriveUnits u;
  u.rated_current_a = 3.0;  // 0x6075 = 3000 mA
  u.rated_torque_nm = 0.64;
  EXPECT_DOUBLE_EQ(u.current_from_drive(500), 1.5);
  EXPECT_DOUBLE_EQ(u.current_from_drive(-1000), -3.0);
  EXPECT_DOUBLE_EQ(u.torque_from_drive(250), 0.16);
}

TEST(DriveUnits, values_that_do_not_fit_are_refused_not_wrapped) {
  DriveUnits u;
  std::int32_t inc = 7;
  EXPECT_FALSE(u.position_to_drive(1e12, inc));
  EXPECT_FALSE(u.position_to_drive(std::nan(""), inc));
  EXPECT_FALSE(u.velocity_to_drive(-1e15, inc));
  EXPECT_EQ(inc, 7);
  u.gear_ratio = 0;
  EXPECT_EQ(u.validate(), "gear_ratio must be > 0");
}

}  // namespace
}  // namespace joule::drives
