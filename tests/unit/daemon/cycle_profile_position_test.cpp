// SPDX-License-Identifier: Apache-2.0
// mode pp against joule-vdrive on a loopback bus, SYNC by SYNC: the cycle hands the move's end to
// the drive's own generator with the new-set-point handshake (every axis of a move in one cycle),
// follows it with the planned trapezoid as its reference, stops it by a new set-point at the rest
// point of its deceleration, and faults an axis whose drive does not acknowledge a set-point.
// Whatever the drive answers, an edge of bit 4 never carries a target nobody planned.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <set>

#include "cycle_harness.hpp"
#include "joule/drives/cia402.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::CycleTest;

constexpr double kIncPerRad = (1 << 20) / (2.0 * std::numbers::pi);

class ProfilePositionCycle : public CycleTest {
 protected:
  struct Sent {
    std::size_t tick;
    std::uint16_t controlword;
    std::int32_t target;
  };
  std::vector<std::vector<Sent>> sent;  // per node: every RPDO the drive received

  void SetUp() override {
    on_drive_frame = [this](const canopen::Frame& f) {
      if (f.id() < 0x202 || f.id() > 0x203 || f.dlc() != 6) return;
      const std::size_t k = f.id() - 0x202;
      if (sent.size() <= k) sent.resize(k + 1);
      sent[k].push_back({ticks, static_cast<std::uint16_t>(f[0] | f[1] << 8),
                         static_cast<std::int32_t>(static_cast<std::uint32_t>(f[2]) | f[3] << 8 | f[4] << 16 |
                                                   static_cast<std::uint32_t>(f[5]) << 24)});
    };
  }
  // The trapezoid as the worker hands it over: 0x6081, 0x6083 and 0x6084 before the move.
  void load(std::size_t node, const profiles::Profile& p) {
    auto& od = nodes[node].drive->dictionary();
    ASSERT_TRUE(od.set_int(drives::od::kProfileVelocity, 0, std::lround(p.peak_velocity() * kIncPerRad)));
    ASSERT_TRUE(od.set_int(drives::od::kProfileAcceleration, 0, std::lround(p.peak_acceleration() * kIncPerRad)));
    ASSERT_TRUE(od.set_int(drives::od::kProfileDeceleration, 0, std::lround(p.peak_acceleration() * kIncPerRad)));
  }
  // The ticks at which a rising edge of bit 4 reached the drive of `node`, with its target.
  std::vector<Sent> edges(std::size_t node) const {
    std::vector<Sent> out;
    bool prev = false;
    for (const Sent& s : sent.at(node)) {
      const bool bit4 = (s.controlword & drives::controlword::kNewSetpoint) != 0;
      if (bit4 && !prev) out.push_back(s);
      prev = bit4;
    }
    return out;
  }
  double position(std::size_t node) { return nodes[node].drive->motor().position_rad(); }
};

TEST_F(ProfilePositionCycle, a_two_axis_move_starts_both_generators_in_one_sync_and_completes_in_its_duration) {
  start({drives::StreamMode::kPp, drives::StreamMode::kPp});
  const profiles::Profile a = profiles::plan_move(profiles::Kind::kTrapezoid, 6.0, 0.5).profile;
  const profiles::Profile b = profiles::plan_move(profiles::Kind::kTrapezoid, -3.0, 0.5).profile;
  load(0, a);
  load(1, b);
  const double start0 = cycle->status().axes[0].reference_rad, start1 = cycle->status().axes[1].reference_rad;
  const std::uint32_t id = move(3, {a, b});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) && finished(id, 1); }, 2s));
  for (std::uint8_t k = 0; k < 2; ++k) {
    const Event& e = *finished(id, k);
    EXPECT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
    EXPECT_TRUE(e.measurement.settled);
    ASSERT_TRUE(std::isfinite(e.measurement.drive_duration_s));
    EXPECT_GE(e.measurement.drive_duration_s, 0.5 - 0.002);
    EXPECT_LE(e.measurement.drive_duration_s, 0.5 + 0.008);
    std::printf("axis %u: the drive took %.4f s of 0.5, max following error %.2e rad\n", k,
                e.measurement.drive_duration_s, e.measurement.max_following_error_rad);
  }
  EXPECT_NEAR(position(0), start0 + 6.0, 1e-3);
  EXPECT_NEAR(position(1), start1 - 3.0, 1e-3);
  // One edge each, in the same cycle, carrying each move's end.
  ASSERT_EQ(edges(0).size(), 1U);
  ASSERT_EQ(edges(1).size(), 1U);
  EXPECT_EQ(edges(0)[0].tick, edges(1)[0].tick);
  EXPECT_EQ(edges(0)[0].target, static_cast<std::int32_t>(std::lround((start0 + 6.0) * kIncPerRad)));
  EXPECT_EQ(edges(1)[0].target, static_cast<std::int32_t>(std::lround((start1 - 3.0) * kIncPerRad)));
  EXPECT_NE(edges(0)[0].controlword & drives::controlword::kChangeSetImmediately, 0);
}

TEST_F(ProfilePositionCycle, a_stop_hands_the_drive_the_rest_point_of_its_deceleration_and_it_stays_there) {
  start({drives::StreamMode::kPp});
  const profiles::Profile a = profiles::plan_move(profiles::Kind::kTrapezoid, 20.0, 1.0).profile;
  load(0, a);
  const double start0 = cycle->status().axes[0].reference_rad;
  const std::uint32_t id = move(1, {a});
  for (int k = 0; k < 200; ++k) tick();  // 0.4 s in: cruising
  const double v = cycle->status().axes[0].reference_velocity_rad_s;
  const double ref = cycle->status().axes[0].reference_rad;
  ASSERT_GT(v, 20.0);
  command(Command::Type::kStop, 1);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kStopped);
  EXPECT_EQ(e.reason, Reason::kStopCommand);
  // The stop's set-point: where the move's own deceleration from the reference rests (one
  // period's motion either way for when the command met the cycle).
  ASSERT_EQ(edges(0).size(), 2U);
  const double rest = edges(0)[1].target / kIncPerRad;
  EXPECT_NEAR(rest, ref + v * v / (2.0 * a.peak_acceleration()), v * 0.004);
  EXPECT_LT(rest, start0 + 20.0);
  for (int k = 0; k < 250; ++k) tick();
  EXPECT_NEAR(position(0), rest, 1e-3);
  EXPECT_EQ(cycle->status().axes[0].phase, Phase::kHolding);
  EXPECT_NEAR(cycle->status().axes[0].reference_rad, rest, 1.0 / kIncPerRad);  // to the increment it went out in
  EXPECT_EQ(edges(0).size(), 2U);
}

// A stop in the cycle right after the start, while bit 4 is still high for the move's set-point:
// the stop's set-point gets an edge of its own, and the drive rests near where it started instead
// of running the whole move.
TEST_F(ProfilePositionCycle, a_stop_right_after_the_start_gets_its_own_edge) {
  start({drives::StreamMode::kPp});
  const profiles::Profile a = profiles::plan_move(profiles::Kind::kTrapezoid, 20.0, 1.0).profile;
  load(0, a);
  const double start0 = cycle->status().axes[0].reference_rad;
  const std::uint32_t id = move(1, {a});
  tick();
  command(Command::Type::kStop, 1);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kStopped);
  for (int k = 0; k < 300; ++k) tick();
  ASSERT_EQ(edges(0).size(), 2U);
  EXPECT_GT(edges(0)[1].tick, edges(0)[0].tick + 1);  // after the first's acknowledgement cleared
  EXPECT_NEAR(position(0), start0, 0.05);
}

// A drive that does not run profile position (its mode was changed behind jouled's back) never
// acknowledges: the axis faults with why and the drive is quick-stopped, no further edge sent.
TEST_F(ProfilePositionCycle, a_set_point_the_drive_never_acknowledges_faults_the_axis_with_a_quick_stop) {
  start({drives::StreamMode::kPp});
  const profiles::Profile a = profiles::plan_move(profiles::Kind::kTrapezoid, 5.0, 0.5).profile;
  load(0, a);
  ASSERT_TRUE(nodes[0].drive->dictionary().set_int(drives::od::kModesOfOperationDisplay, 0,
                                                   static_cast<int>(drives::Mode::kProfileVelocity)));
  const double before = position(0);
  const std::uint32_t id = move(1, {a});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kFault);
  EXPECT_EQ(e.reason, Reason::kNotAcknowledged);
  EXPECT_GE(count(Event::Type::kQuickStop), 1U);
  for (int k = 0; k < 100; ++k) tick();
  EXPECT_EQ(edges(0).size(), 1U);
  EXPECT_NEAR(position(0), before, 1e-3);
}

}  // namespace
}  // namespace joule::daemon
