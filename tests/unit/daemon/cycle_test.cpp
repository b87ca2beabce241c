// SPDX-License-Identifier: Apache-2.0
// jouled's real-time cycle against joule-vdrive's drive on a loopback bus, stepped SYNC by SYNC
// in virtual time: moves of every kind in CSP and CSV, the energy estimate against the drive's
// true energy, refusals, stop ramps, faults and lost heartbeats.
#include "joule/daemon/cycle.hpp"
#include "cycle_harness.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <thread>

#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/sdo_client.hpp"
#include "joule/drives/setup.hpp"
#include "joule/profiles/plan.hpp"
#include "joule/vdrive/virtual_drive.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using testing::CycleTest;

profiles::Motor vdrive_motor() {
  profiles::Motor m;
  const vdrive::MotorParameters p{};
  m.inertia_kg_m2 = p.inertia_kg_m2;
  m.resistance_ohm = p.resistance_ohm;
  m.torque_constant_nm_a = p.torque_constant_nm_a;
  return m;
}

class EveryKind : public CycleTest,
                  public ::testing::WithParamInterface<std::tuple<drives::StreamMode, profiles::Kind>> {};

TEST_P(EveryKind, reaches_the_target_and_measures_the_copper_loss_within_3_percent_of_the_truth) {
  const auto [mode, kind] = GetParam();
  start({mode});
  // Currents near a third of the rated 3 A: 0x6078 counts per mille, so small currents are coarse.
  const double theta = 30.0;
  const profiles::Plan plan = profiles::plan_move(kind, theta, 0.4, {}, vdrive_motor());
  nodes[0].drive->dictionary();  // the truth is the drive's own motor model
  const double before = nodes[0].drive->motor().energy().copper_j;
  const double start_rad = cycle->status().axes[0].position_rad;
  const std::uint32_t id = move(1, {plan.profile});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  const Event& e = *finished(id, 0);
  const double truth = nodes[0].drive->motor().energy().copper_j - before;
  const double predicted = profiles::energy(plan.profile, vdrive_motor()).copper_j;
  EXPECT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
  EXPECT_TRUE(e.measurement.settled);
  EXPECT_NEAR(e.measurement.final_position_rad, start_rad + theta, 2e-3);
  std::printf("%s %-16s copper measured %.5f J, true %.5f J (%+.2f %%), model %.5f J; following error %.4f rad\n",
              mode == drives::StreamMode::kCsp ? "csp" : "csv", std::string(profiles::to_string(kind)).c_str(),
              e.measurement.copper_j, truth, (e.measurement.copper_j / truth - 1) * 100, predicted,
              e.measurement.max_following_error_rad);
  EXPECT_NEAR(e.measurement.copper_j, truth, 0.03 * truth) << "predicted " << predicted;
  EXPECT_NEAR(truth, predicted, 0.10 * predicted);
  EXPECT_GT(e.measurement.peak_current_a, 0.0);
  EXPECT_LT(e.measurement.max_following_error_rad, 0.1);
  EXPECT_GT(e.measurement.electrical_noregen_j, e.measurement.electrical_j - 1e-9);
}

INSTANTIATE_TEST_SUITE_P(CspAndCsv, EveryKind,
                         ::testing::Combine(::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv),
                                            ::testing::ValuesIn(profiles::kAllKinds)),
                         [](const auto& param_info) {
                           std::string name =
                               std::string(std::get<0>(param_info.param) == drives::StreamMode::kCsp ? "csp_"
                                                                                                     : "csv_") +
                               std::string(profiles::to_string(std::get<1>(param_info.param)));
                           for (char& c : name) c = c == '-' ? '_' : c;
                           return name;
                         });

// A CSV drive integrates whatever velocity it holds at each SYNC: a setpoint that does not arrive in
// time (a cycle that missed the kernel's SYNC, a lost RPDO) leaves the drive on the old velocity for
// a period. With bursts of 8 RPDOs lost in every 40 (a starved cycle), the axis still follows the
// reference and rests on its target, and every setpoint stays within the velocity limit.
TEST_F(CycleTest, csv_with_setpoints_lost_follows_the_reference_and_rests_on_its_target) {
  profiles::Limits limits;
  limits.velocity = 150.0;
  start({drives::StreamMode::kCsv}, limits);
  const double theta = 30.0;
  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kOptimal, theta, 0.4, limits, vdrive_motor());
  const double start_rad = cycle->status().axes[0].position_rad;
  std::size_t rpdos = 0, lost = 0;
  double worst_setpoint = 0.0;
  drop_to_drive = [&](const canopen::Frame& f) {
    if (f.id() != canopen::cob::rpdo(1, 2)) return false;
    std::int32_t v = 0;
    std::memcpy(&v, f.payload().data() + 2, 4);  // controlword, then 0x60FF
    worst_setpoint = std::max(worst_setpoint, std::abs(v) * 2.0 * std::numbers::pi / (1 << 20));
    const bool drop = ++rpdos % 40 >= 32;
    lost += drop;
    return drop;
  };
  const std::uint32_t id = move(1, {plan.profile});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  const Event& e = *finished(id, 0);
  std::printf("%zu of %zu RPDOs lost: following error %.4f rad, final %.5f rad from the target\n", lost, rpdos,
              e.measurement.max_following_error_rad, e.measurement.final_position_rad - start_rad - theta);
  EXPECT_GT(lost, 25U);
  EXPECT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
  EXPECT_TRUE(e.measurement.settled);
  EXPECT_NEAR(e.measurement.final_position_rad, start_rad + theta, 2e-3);
  EXPECT_LT(e.measurement.max_following_error_rad, 0.5);
  EXPECT_LE(worst_setpoint, limits.velocity + 1e-3);
}

// Issue 16: a drive that offers neither current nor torque actual value (joule-vdrive hiding
// them, and the rated current) is set up, enabled and moved to its target; its move's energy is
// marked unmeasured rather than reported as zero.
TEST_F(CycleTest, a_drive_without_current_or_torque_moves_with_its_energy_marked_unmeasured) {
  customise_drive = [](vdrive::VirtualDriveConfig& vc) { vc.hidden_objects = {0x6077, 0x6078}; };
  start({drives::StreamMode::kCsp});
  ASSERT_EQ(count(Event::Type::kEnabled), 1U);
  const auto plan = profiles::plan_move(profiles::Kind::kOptimal, 2.0, 0.4);
  const std::uint32_t id = move(1, {plan.profile});
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kCompleted);
  EXPECT_FALSE(e.measurement.energy_measured);
  EXPECT_EQ(e.measurement.copper_j, 0.0);
  EXPECT_NEAR(nodes[0].drive->motor().position_rad(), 2.0, 2e-3);
}

TEST_F(CycleTest, refuses_a_move_to_a_moving_axis_and_stops_within_the_limits) {
  profiles::Limits limits;
  limits.acceleration = 200;
  limits.jerk = 20000;
  start({drives::StreamMode::kCsp}, limits);
  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kOptimal, 6.0, 1.0, limits);
  const std::uint32_t first = move(1, {plan.profile});
  tick();
  const std::uint32_t second = move(1, {plan.profile});
  tick();
  ASSERT_EQ(count(Event::Type::kMoveRefused), 1U);
  EXPECT_EQ(events.back().move_id, second);
  EXPECT_EQ(events.back().reason, Reason::kBusy);
  run_until([] { return false; }, 400ms);
  command(Command::Type::kStop, 1);
  double last_v = cycle->status().axes[0].velocity_rad_s;
  double peak_decel = 0;
  ASSERT_TRUE(run_until(
      [&] {
        const double v = cycle->status().axes[0].velocity_rad_s;
        peak_decel = std::max(peak_decel, (last_v - v) / 0.002);
        last_v = v;
        return finished(first, 0) != nullptr;
      },
      2s));
  EXPECT_EQ(finished(first, 0)->result, MoveResult::kStopped);
  EXPECT_EQ(finished(first, 0)->reason, Reason::kStopCommand);
  EXPECT_LT(finished(first, 0)->measurement.final_position_rad, 6.0);
  EXPECT_LT(peak_decel, 1.2 * limits.acceleration);  // measured: the drive's servo adds its own ripple
  run_until([] { return false; }, 200ms);
  EXPECT_NEAR(cycle->status().axes[0].velocity_rad_s, 0.0, 0.05);
}

TEST_F(CycleTest, a_drive_fault_in_a_two_axis_move_stops_the_other_axis_and_fault_reset_recovers) {
  start({drives::StreamMode::kCsp, drives::StreamMode::kCsv});
  const profiles::Plan a = profiles::plan_move(profiles::Kind::kSCurve, 5.0, 1.0);
  const profiles::Plan b = profiles::plan_move(profiles::Kind::kSCurve, -5.0, 1.0);
  const std::uint32_t id = move(3, {a.profile, b.profile});
  run_until([] { return false; }, 300ms);
  // The drive of node 2 raises 0x5530 (its EMCY comes with it).
  std::vector<std::uint8_t> code{0x30, 0x55};
  nodes[0].drive->dictionary();
  canopen::SdoClient sdo(*master_bus, 2);
  ASSERT_FALSE(sdo.start_download(0x2100, 3, code, t));
  ASSERT_TRUE(run_until([&] { return finished(id, 0) && finished(id, 1); }, 2s));
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kFault);
  EXPECT_EQ(finished(id, 0)->reason, Reason::kDriveFault);
  EXPECT_EQ(finished(id, 0)->error_code, 0x5530);
  EXPECT_EQ(finished(id, 1)->result, MoveResult::kStopped);
  EXPECT_EQ(finished(id, 1)->reason, Reason::kOtherAxis);
  EXPECT_EQ(count(Event::Type::kDriveFault), 1U);
  EXPECT_EQ(cycle->status().axes[0].state, drives::State::kFault);
  // Refused while faulted, then reset and moving again.
  const std::uint32_t refused = move(1, {a.profile});
  tick();
  EXPECT_EQ(events.back().type, Event::Type::kMoveRefused);
  EXPECT_EQ(events.back().move_id, refused);
  command(Command::Type::kFaultReset, 1);
  // The motor coasted in the fault: enabled into its motion, ramped to rest, then free to move.
  ASSERT_TRUE(run_until(
      [&] {
        const AxisStatus& s = cycle->status().axes[0];
        return s.state == drives::State::kOperationEnabled && s.phase == Phase::kHolding;
      },
      2s));
  EXPECT_FALSE(finished(id, 0)->measurement.settled);
  const std::uint32_t again = move(1, {a.profile});
  const bool done = run_until([&] { return finished(again, 0) != nullptr; }, 3s);
  for (const Event& e : events) {
    if (!done && e.move_id == again) ADD_FAILURE() << "event " << int(e.type) << ": " << to_string(e.reason);
  }
  ASSERT_TRUE(done);
  EXPECT_EQ(finished(again, 0)->result, MoveResult::kCompleted);
}

TEST_F(CycleTest, a_lost_heartbeat_marks_the_axis_lost_and_refuses_moves_until_it_returns) {
  start({drives::StreamMode::kCsp});
  ASSERT_TRUE(run_until([&] { return cycle->status().axes[0].nmt_heard; }, 1s));
  canopen::SdoClient sdo(*master_bus, 2);
  std::vector<std::uint8_t> off{0};
  ASSERT_FALSE(sdo.start_download(0x2100, 1, off, t));
  ASSERT_TRUE(run_until([&] { return cycle->status().axes[0].lost; }, 1s));
  EXPECT_EQ(count(Event::Type::kHeartbeatLost), 1U);
  const std::uint32_t id = move(1, {profiles::plan_move(profiles::Kind::kOptimal, 1.0, 0.5).profile});
  tick();
  ASSERT_EQ(events.back().type, Event::Type::kMoveRefused) << static_cast<int>(events.back().type);
  EXPECT_EQ(events.back().move_id, id);
  EXPECT_EQ(events.back().reason, Reason::kLost);
  std::vector<std::uint8_t> on{1};
  tick();
  canopen::SdoClient again_sdo(*master_bus, 2);  // the first never hears its answer: the cycle takes it
  ASSERT_FALSE(again_sdo.start_download(0x2100, 1, on, t));
  ASSERT_TRUE(run_until([&] { return !cycle->status().axes[0].lost; }, 1s));
  EXPECT_EQ(count(Event::Type::kHeartbeatRecovered), 1U);
  const std::uint32_t again = move(1, {profiles::plan_move(profiles::Kind::kOptimal, 1.0, 0.5).profile});
  ASSERT_TRUE(run_until([&] { return finished(again, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(again, 0)->result, MoveResult::kCompleted);
}

TEST_F(CycleTest, sends_its_own_heartbeat_and_a_foreign_sync_or_nmt_ends_the_move_but_its_own_nmt_does_not) {
  start({drives::StreamMode::kCsp});
  std::size_t heartbeats = 0;
  on_drive_frame = [&](const canopen::Frame& f) { heartbeats += f.id() == 0x77F && f.dlc() == 1 && f[0] == 0x05; };
  run_until([] { return false; }, 1000ms);
  EXPECT_GE(heartbeats, 9U);
  EXPECT_LE(heartbeats, 11U);
  auto other = net.connect("another master");
  const profiles::Plan plan = profiles::plan_move(profiles::Kind::kSCurve, 5.0, 1.0);
  // jouled's own NMT command (the worker says so first) changes nothing.
  std::uint32_t id = move(1, {plan.profile});
  run_until([] { return false; }, 100ms);
  cycle->expect_own_nmt();
  ASSERT_FALSE(other->send(canopen::nmt_frame(canopen::NmtCommand::kStart, 2)));
  run_until([&] { return finished(id, 0) != nullptr; }, 2s);
  ASSERT_NE(finished(id, 0), nullptr);
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kCompleted);
  EXPECT_EQ(count(Event::Type::kOtherMaster), 0U);
  // Another master's SYNC in a move: the move ends with the reason, the axis ramps down.
  for (const bool sync : {true, false}) {
    id = move(1, {profiles::plan_move(profiles::Kind::kSCurve, sync ? -5.0 : 5.0, 1.0).profile});
    run_until([] { return false; }, 200ms);
    ASSERT_FALSE(other->send(sync ? canopen::Frame::data(0x080, {}, canopen::IdFormat::kStandard)
                                  : canopen::nmt_frame(canopen::NmtCommand::kStart, 5)));  // to a node not ours
    run_until([&] { return finished(id, 0) != nullptr; }, 2s);
    ASSERT_NE(finished(id, 0), nullptr);
    EXPECT_EQ(finished(id, 0)->result, MoveResult::kFault);
    EXPECT_EQ(finished(id, 0)->reason, Reason::kOtherMaster);
    run_until([] { return false; }, 500ms);
  }
  EXPECT_EQ(count(Event::Type::kOtherMaster), 2U);
}

TEST_F(CycleTest, shutdown_ramps_a_moving_axis_down_disables_it_and_completes) {
  start({drives::StreamMode::kCsp});
  const std::uint32_t id = move(1, {profiles::plan_move(profiles::Kind::kTrapezoid, 8.0, 1.0).profile});
  run_until([] { return false; }, 300ms);
  command(Command::Type::kShutdown, 0);
  ASSERT_TRUE(run_until([&] { return cycle->shutdown_complete(); }, 3s));
  ASSERT_NE(finished(id, 0), nullptr);
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kStopped);
  EXPECT_EQ(finished(id, 0)->reason, Reason::kShutdown);
  EXPECT_NE(cycle->status().axes[0].state, drives::State::kOperationEnabled);
  EXPECT_EQ(count(Event::Type::kShutdownComplete), 1U);
}

}  // namespace
}  // namespace joule::daemon
