// SPDX-License-Identifier: Apache-2.0
// The virtual drive's cascade tracking joule's own profiles in CSP, SYNC by SYNC.
#include "joule/vdrive/servo_loop.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "joule/profiles/energy.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::vdrive {
namespace {

MotorParameters small_servo() {
  MotorParameters m;
  m.inertia_kg_m2 = 1.2e-4;
  m.resistance_ohm = 0.9;
  m.torque_constant_nm_a = 0.11;
  m.viscous_nm_s_rad = 2e-5;
  m.coulomb_nm = 0.005;
  m.current_limit_a = 20.0;
  return m;
}

struct Tracked {
  double max_following_error = 0.0;
  double final_error = 0.0;
  double copper_j = 0.0;
};

Tracked track(const profiles::Profile& p, const MotorParameters& m, double sync_s, int substeps) {
  ServoLoop loop(m);
  loop.hold();
  Tracked r;
  const double dt = sync_s / substeps;
  const auto move_cycles = static_cast<int>(std::ceil(p.duration() / sync_s));
  const int cycles = move_cycles + static_cast<int>(0.2 / sync_s);
  for (int k = 1; k <= cycles; ++k) {
    loop.set_position_target(p.at(std::min(k * sync_s, p.duration())).position, sync_s);
    for (int s = 0; s < substeps; ++s) {
      loop.step(dt);
      r.max_following_error = std::max(r.max_following_error, std::abs(loop.following_error_rad()));
    }
    // The drive interpolates one period behind: the move ends a period after its last target.
    if (k == move_cycles + 1) r.copper_j = loop.motor().energy().copper_j;
  }
  r.final_error = loop.motor().position_rad() - p.theta();
  return r;
}

TEST(ServoLoop, tracks_every_profile_kind_in_csp_with_bounded_following_error) {
  const MotorParameters m = small_servo();
  profiles::Motor motor;
  motor.inertia_kg_m2 = m.inertia_kg_m2;
  motor.resistance_ohm = m.resistance_ohm;
  motor.torque_constant_nm_a = m.torque_constant_nm_a;
  motor.viscous_nm_s_rad = m.viscous_nm_s_rad;
  motor.constant_torque_nm = m.coulomb_nm;
  for (profiles::Kind k : {profiles::Kind::kTrapezoid, profiles::Kind::kQuadraticSpline, profiles::Kind::kSCurve,
                           profiles::Kind::kAsCurve, profiles::Kind::kOptimal}) {
    const profiles::Limits l{profiles::Limits::kNone, profiles::Limits::kNone,
                             k == profiles::Kind::kTrapezoid ? profiles::Limits::kNone : 5000.0};
    const auto plan = profiles::plan_move(k, 6.2832, 0.8, l);
    const Tracked t = track(plan.profile, m, 1e-3, 8);
    const double predicted = profiles::energy(plan.profile, motor).copper_j;
    std::printf("%-16s max following error %.5f rad, final %.2e rad, copper %.5f J (model %.5f J, %+.1f %%)\n",
                std::string(profiles::to_string(k)).c_str(), t.max_following_error, t.final_error, t.copper_j,
                predicted, (t.copper_j / predicted - 1) * 100);
    EXPECT_LT(t.max_following_error, 0.02) << profiles::to_string(k);
    EXPECT_LT(std::abs(t.final_error), 1e-3) << profiles::to_string(k);
    EXPECT_NEAR(t.copper_j, predicted, 0.03 * predicted) << profiles::to_string(k);
  }
}

// The demand is continuous across every SYNC, also where the targets stop changing: the segment
// that ends at the last target must not drop its velocity before the next SYNC (it once did, on
// its last servo step, a current spike no real interpolator makes).
TEST(ServoLoop, csp_demand_is_continuous_when_the_targets_stop) {
  ServoLoop loop(small_servo());
  loop.hold();
  constexpr double sync_s = 4e-3, v = 20.0;
  constexpr int substeps = 64;
  double previous = 0.0, worst_jump = 0.0;
  for (int k = 1; k <= 30; ++k) {
    loop.set_position_target(v * sync_s * std::min(k, 15), sync_s);  // a ramp, then the same target
    for (int s = 0; s < substeps; ++s) {
      loop.step(sync_s / substeps);
      worst_jump = std::max(worst_jump, std::abs(loop.demand_velocity_rad_s() - previous));
      previous = loop.demand_velocity_rad_s();
    }
  }
  // Catmull-Rom over the ramp's corner keeps |a| <= 2v/T, so one servo step changes the velocity
  // by at most 2v/64 (0.63 rad/s); the old drop at the segment's end was v/2 = 10 rad/s at once.
  EXPECT_LE(worst_jump, 2.0 * v / substeps * 1.01);
  EXPECT_EQ(loop.demand_velocity_rad_s(), 0.0);
  EXPECT_DOUBLE_EQ(loop.demand_position_rad(), v * sync_s * 15);
}

// Issue 28: CSP targets come in whole increments. On a 4096-count encoder a drive tuned for a fine
// one (no feed-forward filter) turns that staircase into current: a gentle 1 rad move in 1 s (a
// predicted peak of 6 mA) cost many times its copper. Tuned for its encoder, the drive's copper
// is the plan's, within 60 %, at every resolution from 4096 to 2^20, with the lag its filter adds.
TEST(ServoLoop, tuned_for_its_encoder_a_coarse_staircase_of_targets_costs_the_plans_copper) {
  MotorParameters m;  // the axis: 1e-4 kg m^2, 1 ohm, 0.1 N m/A, rated 3 A
  m.current_limit_a = 9.0;
  profiles::Motor motor;
  motor.inertia_kg_m2 = m.inertia_kg_m2;
  motor.resistance_ohm = m.resistance_ohm;
  motor.torque_constant_nm_a = m.torque_constant_nm_a;
  const auto plan = profiles::plan_move(profiles::Kind::kOptimal, 1.0, 1.0, profiles::Limits{});
  const double predicted = profiles::energy(plan.profile, motor).copper_j;
  constexpr double sync_s = 2e-3;
  constexpr int substeps = 32;  // the drive's 16 kHz
  for (const double counts : {4096.0, 16384.0, 65536.0, 1048576.0}) {
    const double q = 2.0 * std::numbers::pi / counts;
    double copper[2] = {0.0, 0.0}, worst_error[2] = {0.0, 0.0};
    for (int tuned = 0; tuned < 2; ++tuned) {
      ServoLoop loop(m, tuned == 1 ? tuned_for_encoder({}, m, counts, 3.0) : ServoTuning{});
      loop.hold();
      const auto cycles = static_cast<int>(plan.profile.duration() / sync_s) + 100;
      for (int k = 1; k <= cycles; ++k) {
        const double target = plan.profile.at(std::min(k * sync_s, plan.profile.duration())).position;
        loop.set_position_target(std::round(target / q) * q, sync_s);  // as the bus carries it
        for (int s = 0; s < substeps; ++s) loop.step(sync_s / substeps);
        worst_error[tuned] = std::max(worst_error[tuned], std::abs(loop.following_error_rad()));
      }
      copper[tuned] = loop.motor().energy().copper_j;
    }
    const ServoTuning t = tuned_for_encoder({}, m, counts, 3.0);
    std::printf(
        "%8.0f counts: filter %5.1f Hz, copper %.3g J tuned, %.3g J untuned (plan %.3g J), "
        "following error %.4f rad\n",
        counts, t.feed_forward_filter_hz, copper[1], copper[0], predicted, worst_error[1]);
    EXPECT_NEAR(copper[1], predicted, 0.6 * predicted) << counts;
    EXPECT_LT(worst_error[1], 0.03) << counts;  // the filter's lag at 1.5 rad/s, and a count
    if (counts <= 16384.0) {
      EXPECT_GT(copper[0], 10.0 * predicted) << counts;  // what the issue saw
    }
    if (counts >= 1048576.0) {
      EXPECT_EQ(t.feed_forward_filter_hz, 0.0);  // finer than the loops follow
    }
  }
}

TEST(ServoLoop, csv_reaches_the_commanded_velocity) {
  ServoLoop loop(small_servo());
  loop.hold();
  loop.set_velocity_target(50.0);
  for (int s = 0; s < 4000; ++s) loop.step(1.25e-4);
  EXPECT_NEAR(loop.motor().velocity_rad_s(), 50.0, 0.05);
  loop.release();
  for (int s = 0; s < 80000; ++s) loop.step(1.25e-4);
  EXPECT_EQ(loop.motor().velocity_rad_s(), 0.0);  // coasts to rest on friction
}

}  // namespace
}  // namespace joule::vdrive
