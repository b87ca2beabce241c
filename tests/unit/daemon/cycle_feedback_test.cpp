// SPDX-License-Identifier: Apache-2.0
// What jouled sends when what it receives is wrong: each case of the feedback trust issue on the
// loopback bus, SYNC by SYNC, with the vcan tests' limits (200 rad/s, 4000 rad/s², following
// error 5 rad, SYNC every 2 ms, 2^20 increments a turn). Every RPDO to the drive is recorded
// and judged: its targets must lie within the move or on the last trusted position, its
// controlwords must never let a moving motor coast, and the drive's own motor (joule-vdrive's
// truth) must end where the plan or a quick stop puts it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "cycle_harness.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

constexpr double kIncPerRad = (1 << 20) / (2.0 * std::numbers::pi);

std::int32_t increments(double rad) { return static_cast<std::int32_t>(std::llround(rad * kIncPerRad)); }

canopen::Frame tpdo1(std::uint16_t sw, double position_rad) {
  return testing::tpdo1_frame(sw, increments(position_rad));
}

struct Rpdo {
  std::size_t tick;
  std::uint16_t controlword;
  std::int32_t target;
};

class FeedbackCases : public testing::CycleTest {
 protected:
  std::vector<Rpdo> rpdos;
  std::unique_ptr<canopen::LoopbackBus> garbage = net.connect("garbage");
  std::size_t move_tick = 0;  // the tick a move starts in

  void start_axis(drives::StreamMode mode, double following_error_rad = 5.0,
                  std::chrono::milliseconds feedback_timeout = 0ms) {
    customise_axis = [following_error_rad, feedback_timeout](AxisSetup& a) {
      a.following_error_rad = following_error_rad;
      a.feedback_timeout = feedback_timeout;
    };
    profiles::Limits limits;
    limits.velocity = 200.0;
    limits.acceleration = 4000.0;
    limits.jerk = 4e6;
    on_drive_frame = [this](const canopen::Frame& f) {
      if (f.id() != 0x202 || f.dlc() < 6) return;
      rpdos.push_back(
          {ticks, static_cast<std::uint16_t>(f[0] | f[1] << 8),
           static_cast<std::int32_t>(f[2] | f[3] << 8 | f[4] << 16 | static_cast<std::uint32_t>(f[5]) << 24)});
    };
    start({mode}, limits);
    run_until([] { return false; }, 50ms);
  }
  void send_garbage(const canopen::Frame& f) { ASSERT_FALSE(garbage->send(f)); }
  double position() const { return cycle->status().axes[0].position_rad; }
  double motor() const { return nodes[0].drive->motor().position_rad(); }
  std::uint32_t move_by(double theta, double duration) {
    const std::uint32_t id = move(1, {profiles::plan_move(profiles::Kind::kOptimal, theta, duration).profile});
    move_tick = ticks;
    return id;
  }
  // The worst distance of a CSP target from [lo, hi] (rad), from `from` on.
  double worst_target_outside(double lo, double hi, std::size_t from = 0) const {
    double worst = 0.0;
    for (const Rpdo& r : rpdos) {
      if (r.tick < from) continue;
      const double rad = r.target / kIncPerRad;
      worst = std::max({worst, lo - rad, rad - hi});
    }
    return worst;
  }
  // Controlwords that let a motor coast (Disable Voltage) from `from` to `to`.
  std::size_t coasting_controlwords(std::size_t from, std::size_t to) const {
    std::size_t n = 0;
    for (const Rpdo& r : rpdos) n += r.tick >= from && r.tick < to && (r.controlword & 0x0002) == 0;
    return n;
  }
  std::size_t controlwords(std::uint16_t cw, std::size_t from) const {
    std::size_t n = 0;
    for (const Rpdo& r : rpdos) n += r.tick >= from && (r.controlword & 0x008F) == cw;
    return n;
  }
};

// Case 1: a Fault Reaction Active frame inside the window, in place of the real sample: one
// frame, contradicted by the next: garbage, not acted on. A Fault frame at -253 rad long after is
// a jump of an enabled drive: a fault, a quick stop, never a target.
TEST_F(FeedbackCases, a_fault_reaction_frame_is_garbage_and_a_jump_to_minus_253_rad_is_never_a_target) {
  start_axis(drives::StreamMode::kCsp);
  const double p0 = position();
  std::size_t garbage_at = 0, jump_at = 0;
  drop_from_drive = [&](const canopen::Frame& f) {
    return f.id() == 0x182 && (ticks == garbage_at || ticks == jump_at);
  };
  before_drives = [&] {
    if (ticks == garbage_at) send_garbage(tpdo1(0x061F, position() + 0.07));  // Fault Reaction Active
    if (ticks == jump_at) send_garbage(tpdo1(0x0008, -253.0));                // Fault far away
  };
  const std::uint32_t id = move_by(12.0, 2.0);
  garbage_at = move_tick + 500;
  jump_at = move_tick + 930;
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  run_until([] { return false; }, 1s);
  EXPECT_EQ(count(Event::Type::kGarbageState), 1U);
  EXPECT_EQ(coasting_controlwords(move_tick, jump_at + 1), 0U) << "Disable Voltage in the move";
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kFault);
  EXPECT_EQ(e.reason, Reason::kPositionJump);
  EXPECT_EQ(count(Event::Type::kEnabledJump), 1U);
  EXPECT_EQ(count(Event::Type::kQuickStop), 1U);
  EXPECT_GT(controlwords(0x0002, jump_at), 0U) << "Quick Stop";
  EXPECT_LE(worst_target_outside(p0, p0 + 12.0), 1e-3);
  EXPECT_LT(std::abs(motor() - (p0 + 12.0)), 1.0);  // where the quick stop put it, near the end
}

// Case 2: the real samples missing for 6 cycles and a constant Operation Enabled frame 50 rad away
// each cycle, then both: never a new origin, the enabled drive quick-stops inside its move.
TEST_F(FeedbackCases, agreeing_foreign_frames_never_become_the_origin_of_an_enabled_drive) {
  start_axis(drives::StreamMode::kCsp);
  const double p0 = position();
  drop_from_drive = [&](const canopen::Frame& f) {
    return f.id() == 0x182 && ticks >= move_tick + 300 && ticks < move_tick + 306;
  };
  before_drives = [&] {
    if (ticks >= move_tick + 300 && ticks < move_tick + 350) send_garbage(tpdo1(0x0637, p0 + 53.0));
  };
  const std::uint32_t id = move_by(12.0, 2.0);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  run_until([] { return false; }, 1s);
  EXPECT_EQ(finished(id, 0)->reason, Reason::kPositionJump);
  EXPECT_EQ(count(Event::Type::kTwoSources), 1U);  // once the real drive answers again beside it
  EXPECT_EQ(finished(id, 0)->measurement.settled, false);
  EXPECT_LE(worst_target_outside(p0, p0 + 12.0), 1e-3);
  EXPECT_LT(motor(), p0 + 12.0);
  EXPECT_EQ(cycle->status().axes[0].two_sources, true);
  // Nothing follows either source until a fault reset.
  const std::size_t now = ticks;
  run_until([] { return false; }, 200ms);
  for (const Rpdo& r : rpdos) {
    if (r.tick >= now) {
      EXPECT_EQ(r.target, rpdos.back().target);
    }
  }
}

// Case 3: one frame of another state in place of the real sample, then a frame in Operation
// Enabled half a radian off: the move goes on, with Enable Operation in every RPDO.
TEST_F(FeedbackCases, one_unconfirmed_frame_of_another_state_is_not_acted_on) {
  start_axis(drives::StreamMode::kCsp);
  for (const std::uint16_t sw : {std::uint16_t{0x0617}, std::uint16_t{0x0250}, std::uint16_t{0x0233},
                                 std::uint16_t{0x0208}}) {  // QSA, SOD, Switched On, Fault
    SCOPED_TRACE(sw);
    const double p0 = position();
    std::size_t at = 0;
    drop_from_drive = [&](const canopen::Frame& f) { return f.id() == 0x182 && (ticks == at || ticks == at + 1); };
    before_drives = [&] {
      if (ticks == at) send_garbage(tpdo1(sw, position() + 0.01));
      if (ticks == at + 1) send_garbage(tpdo1(0x0637, position() + 0.5));
    };
    const std::uint32_t id = move_by(12.0, 1.0);
    at = move_tick + 200;
    ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
    EXPECT_EQ(finished(id, 0)->result, MoveResult::kCompleted);
    for (const Rpdo& r : rpdos) {
      if (r.tick > move_tick) {
        EXPECT_EQ(r.controlword, 0x000F) << "tick " << r.tick;
      }
    }
    EXPECT_LE(worst_target_outside(p0, p0 + 12.0, move_tick), 1e-3);
    EXPECT_NEAR(position(), p0 + 12.0, 0.01);
    run_until([] { return false; }, 50ms);
  }
  EXPECT_EQ(count(Event::Type::kGarbageState), 4U);
}

// Case 4: CSV with the samples gone for 100 and 1000 cycles: no velocity setpoint above the
// limit, the hold correction never from a stale sample, and the feedback lost within its timeout.
TEST_F(FeedbackCases, csv_setpoints_stay_within_the_velocity_limit_whatever_the_samples) {
  start_axis(drives::StreamMode::kCsv);
  const double limit_units = 200.0 * kIncPerRad;  // joule-vdrive's velocity unit is an increment a second
  for (const std::size_t gap : {100U, 1000U}) {
    command(Command::Type::kFaultReset, 1);
    tick();  // the status before it still says enabled
    ASSERT_TRUE(run_until(
        [&] {
          return cycle->status().axes[0].enable == drives::EnableStatus::kEnabled &&
                 cycle->status().axes[0].phase == Phase::kHolding;
        },
        2s));
    const double m0 = motor();
    const std::size_t from = ticks + 10;
    drop_from_drive = [&](const canopen::Frame& f) {
      return (f.id() == 0x182 || f.id() == 0x282) && ticks >= from && ticks < from + gap;
    };
    // Meanwhile the reference moves: the drive follows the velocity alone.
    const std::uint32_t id = move_by(3.0, 0.5);
    const bool ended = run_until([&] { return finished(id, 0) != nullptr; }, 3s);
    for (const Event& e : events) {
      if (!ended && e.move_id == id) ADD_FAILURE() << int(e.type) << " " << to_string(e.reason);
    }
    ASSERT_TRUE(ended);
    run_until([] { return false; }, std::chrono::milliseconds(2 * gap + 200));
    double worst = 0.0;
    for (const Rpdo& r : rpdos) worst = std::max(worst, std::abs(static_cast<double>(r.target)));
    EXPECT_LE(worst, limit_units) << "gap " << gap;
    EXPECT_EQ(finished(id, 0)->reason, Reason::kFeedbackLost) << "gap " << gap;
    EXPECT_LT(std::abs(motor() - m0), 3.5) << "gap " << gap;
    drop_from_drive = nullptr;
  }
  EXPECT_EQ(count(Event::Type::kFeedbackLost), 2U);
}

// Case 5: after a boot-up the first sample is garbage (Fault Reaction Active, 1140 rad away): it
// is no target, and nothing stays latched once the drive's own samples come.
TEST_F(FeedbackCases, after_a_boot_up_a_garbage_first_sample_is_no_target_and_latches_nothing) {
  start_axis(drives::StreamMode::kCsp);
  const double p0 = position();
  nodes[0].drive->boot(t);
  std::size_t booted_at = ticks;
  run_until([] { return false; }, 20ms);
  ASSERT_TRUE(cycle->status().axes[0].needs_setup);
  // Reconfigured, jouled starts it (the cycle hears the worker's NMT) and enables it.
  auto worker = net.connect("worker");
  cycle->expect_own_nmt();
  ASSERT_FALSE(worker->send(canopen::nmt_frame(canopen::NmtCommand::kStart, 2)));
  command(Command::Type::kEnable, 1);
  bool sent = false;
  drop_from_drive = [&](const canopen::Frame& f) { return f.id() == 0x182 && !sent; };
  before_drives = [&] {
    if (!sent) send_garbage(tpdo1(0x061F, p0 - 1139.6));
    sent = true;
  };
  ASSERT_TRUE(run_until([&] { return cycle->status().axes[0].enable == drives::EnableStatus::kEnabled; }, 500ms));
  EXPECT_LE(worst_target_outside(p0 - 0.01, p0 + 0.01, booted_at), 1e-3);
  EXPECT_EQ(cycle->status().axes[0].state, drives::State::kOperationEnabled);
  EXPECT_EQ(count(Event::Type::kDriveFault), 0U);
}

// Case 6: the drive's TPDOs stop mid-move (its heartbeat goes on): "feedback lost" within the
// timeout (ten periods), the move ends with it, the drive quick-stops; never "completed".
TEST_F(FeedbackCases, a_drive_whose_tpdos_stop_is_noticed_and_quick_stopped) {
  start_axis(drives::StreamMode::kCsp);
  drop_from_drive = [&](const canopen::Frame& f) {
    return (f.id() == 0x182 || f.id() == 0x282) && ticks >= move_tick + 200 && ticks < move_tick + 1800;
  };
  const std::uint32_t id = move_by(12.0, 2.0);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 3s));
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kFault);
  EXPECT_EQ(e.reason, Reason::kFeedbackLost);
  const std::size_t lost_tick = event_ticks[static_cast<std::size_t>(&e - events.data())];
  EXPECT_LE(lost_tick, move_tick + 200 + 12);
  EXPECT_EQ(count(Event::Type::kFeedbackLost), 1U);
  EXPECT_GT(controlwords(0x0002, lost_tick), 0U);
  EXPECT_EQ(coasting_controlwords(move_tick, lost_tick + 1500), 0U);
}

// Case 7: 300 EMCYs a cycle (two codes, alternating) while the worker reads its events only
// every 200 cycles: EMCYs are coalesced and dropped first, the move's end is never lost.
TEST_F(FeedbackCases, an_emcy_flood_never_loses_a_moves_end) {
  start_axis(drives::StreamMode::kCsp);
  const std::uint32_t id = move_by(5.0, 0.5);
  for (int k = 0; k < 800; ++k) {
    for (int n = 0; n < 300; ++n) {
      const std::array<std::uint8_t, 8> emcy{0x00, static_cast<std::uint8_t>(n % 2 ? 0xFF : 0xFE), 0, 0, 0, 0, 0, 0};
      ASSERT_FALSE(garbage->send(canopen::Frame::data(0x082, emcy)));
    }
    cycle->step(t);
    drain_drives();
    t += kPeriod;
    ++ticks;
    if (k % 200 == 199) {
      Event e;
      while (cycle->next_event(e)) events.push_back(e), event_ticks.push_back(ticks);
    }
  }
  ASSERT_NE(finished(id, 0), nullptr);
  EXPECT_EQ(finished(id, 0)->result, MoveResult::kCompleted);
  EXPECT_GT(cycle->status().stats.event_queue_full, 0U);  // reports were dropped, counted
  std::size_t emcy_events = 0, emcys = 0;
  for (const Event& e : events) {
    if (e.type == Event::Type::kEmcy) ++emcy_events, emcys += e.count;
  }
  std::printf("240000 EMCYs: %zu events carrying %zu of them, %llu reports dropped\n", emcy_events, emcys,
              static_cast<unsigned long long>(cycle->status().stats.event_queue_full));
}

// Case 8: a following error (the drive cannot follow) quick-stops the drive, which brakes on
// its own ramp (0x6085); once it rests, Disable Operation. Never Disable Voltage in between.
TEST_F(FeedbackCases, a_following_error_quick_stops_then_disables_operation_at_rest) {
  customise_setup = [](drives::DriveSetupConfig& dc) { dc.quick_stop_option = 6; };  // stop, then hold in QSA
  start_axis(drives::StreamMode::kCsp, 1e-3);
  const double p0 = position();
  const std::uint32_t id = move_by(20.0, 0.5);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(id, 0)->reason, Reason::kFollowingError);
  ASSERT_TRUE(run_until([&] { return count(Event::Type::kQuickStopRested) == 1; }, 2s));
  const std::size_t fault = event_ticks[static_cast<std::size_t>(finished(id, 0) - events.data())];
  std::size_t rested = 0;
  for (std::size_t i = 0; i < events.size(); ++i) {
    if (events[i].type == Event::Type::kQuickStopRested) rested = event_ticks[i];
  }
  run_until([] { return false; }, 20ms);
  EXPECT_GT(controlwords(0x0002, fault), 0U);
  EXPECT_EQ(coasting_controlwords(move_tick, rested), 0U);
  EXPECT_GT(controlwords(0x0007, rested + 1), 0U) << "Disable Operation at rest";
  EXPECT_EQ(cycle->status().axes[0].state, drives::State::kQuickStopActive);
  EXPECT_NEAR(nodes[0].drive->motor().velocity_rad_s(), 0.0, 1e-2);
  EXPECT_LE(worst_target_outside(p0, p0 + 20.0), 1e-3);
}

// A starved drive (a loaded host) answers its SYNCs late, 40 at once: until they come, its last
// sample belongs to a reference older than the pipeline's delay. That is no following error at
// 90 rad/s (7.2 rad of travel against 5); a drive that does not follow still is (the case above).
TEST_F(FeedbackCases, the_late_answers_of_a_starved_drive_are_no_following_error) {
  start_axis(drives::StreamMode::kCsp, 5.0, 200ms);  // the vcan tests' feedback timeout is longer still
  const double p0 = position();
  const std::uint32_t id = move_by(30.0, 0.5);
  for (const std::size_t from : {100U, 160U}) {
    run_until([&] { return ticks >= move_tick + from; }, 1s);
    drives_starved = true;
    run_until([&] { return ticks >= move_tick + from + 40; }, 1s);
    drives_starved = false;
  }
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  const Event& e = *finished(id, 0);
  EXPECT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
  EXPECT_EQ(count(Event::Type::kQuickStop), 0U);
  EXPECT_NEAR(motor(), p0 + 30.0, 1e-3);
  EXPECT_LE(worst_target_outside(p0, p0 + 30.0), 1e-3);
  EXPECT_LT(e.measurement.max_following_error_rad, 0.5);
}

// Case 9: a second node answers as node 2 (a replay of one frame, each SYNC, beside the real
// drive): two TPDOs a SYNC are two sources; the drive quick-stops, nothing follows either.
TEST_F(FeedbackCases, a_second_node_on_the_same_id_is_two_sources_and_neither_is_followed) {
  start_axis(drives::StreamMode::kCsp);
  const double p0 = position();
  before_drives = [&] {
    if (ticks >= move_tick + 100) send_garbage(tpdo1(0x0637, p0 + 1.0));
  };
  const std::uint32_t id = move_by(6.0, 1.0);
  ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; }, 2s));
  EXPECT_EQ(finished(id, 0)->reason, Reason::kTwoSources);
  ASSERT_EQ(count(Event::Type::kTwoSources), 1U);
  for (const Event& e : events) {
    if (e.type == Event::Type::kTwoSources) {
      EXPECT_EQ(e.cob_id, 0x182);
    }
  }
  const std::size_t at = ticks;
  run_until([] { return false; }, 500ms);
  for (const Rpdo& r : rpdos) {
    if (r.tick >= at) {
      EXPECT_EQ(r.target, rpdos.back().target);
    }
  }
  EXPECT_LE(worst_target_outside(p0, p0 + 6.0), 1e-3);
  // A move is refused while the two answer; a fault reset does not help while they do.
  const std::uint32_t refused = move_by(1.0, 0.5);
  tick();
  const auto r = std::find_if(events.begin(), events.end(), [&](const Event& e) { return e.move_id == refused; });
  ASSERT_NE(r, events.end());
  EXPECT_EQ(r->type, Event::Type::kMoveRefused);
  EXPECT_EQ(r->reason, Reason::kTwoSources);
}

// Enabling a motor that a load turns (an axis without a brake, falling while disabled): jouled
// enables it into its motion and ramps it to rest, without a following error.
TEST_F(FeedbackCases, enabling_a_falling_load_catches_it_and_brings_it_to_rest) {
  customise_drive = [](vdrive::VirtualDriveConfig& vc) { vc.motor.load_nm = 0.02; };
  start_axis(drives::StreamMode::kCsp);
  command(Command::Type::kDisable, 1);
  ASSERT_TRUE(run_until([&] { return cycle->status().axes[0].state == drives::State::kSwitchOnDisabled; }, 1s));
  run_until([] { return false; }, 60ms);  // it falls
  const double falling = nodes[0].drive->motor().velocity_rad_s();
  ASSERT_LT(falling, -1.0);
  events.clear();
  command(Command::Type::kEnable, 1);
  ASSERT_TRUE(run_until(
      [&] {
        const AxisStatus& s = cycle->status().axes[0];
        return s.enable == drives::EnableStatus::kEnabled && s.phase == Phase::kHolding;
      },
      2s));
  run_until([] { return false; }, 100ms);
  std::printf("enabled at %.2f rad/s: at rest %.4f rad/s\n", falling, nodes[0].drive->motor().velocity_rad_s());
  EXPECT_NEAR(nodes[0].drive->motor().velocity_rad_s(), 0.0, 0.05);
  EXPECT_EQ(count(Event::Type::kQuickStop), 0U);
  EXPECT_EQ(count(Event::Type::kEnableFailed), 0U);
}

}  // namespace
}  // namespace joule::daemon
