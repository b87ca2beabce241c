// SPDX-License-Identifier: Apache-2.0
// The cyclic CSP/CSV driver, byte for byte: TPDOs in, RPDOs out, enabled SYNC by SYNC.
#include "joule/drives/cyclic_drive.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "joule/canopen/candump_log.hpp"

namespace joule::drives {
namespace {

using namespace std::chrono_literals;
using canopen::format_frame;
using canopen::parse_frame;

DriveUnits units() {
  DriveUnits u;
  u.increments_per_revolution = 4096;
  u.rated_current_a = 2.0;
  u.rated_torque_nm = 0.5;
  return u;
}

// TPDO1 of node 2: statusword, position, current.
canopen::Frame tpdo1(std::uint16_t sw, std::int32_t pos, std::int16_t cur) {
  const auto p = static_cast<std::uint32_t>(pos);
  const auto c = static_cast<std::uint16_t>(cur);
  const std::array<std::uint8_t, 8> b{static_cast<std::uint8_t>(sw),      static_cast<std::uint8_t>(sw >> 8),
                                      static_cast<std::uint8_t>(p),       static_cast<std::uint8_t>(p >> 8),
                                      static_cast<std::uint8_t>(p >> 16), static_cast<std::uint8_t>(p >> 24),
                                      static_cast<std::uint8_t>(c),       static_cast<std::uint8_t>(c >> 8)};
  return canopen::Frame::data(0x182, b);
}

// One SYNC period: the SYNC goes out, the drive answers with these frames.
void period(CyclicDrive& d, std::initializer_list<canopen::Frame> frames, CyclicDrive::TimePoint t = {}) {
  d.on_sync();
  for (const auto& f : frames) d.on_frame(f, t);
}

TEST(CyclicDrive, decodes_feedback_into_si_units_once_three_samples_agree) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  const auto t = CyclicDrive::TimePoint{};
  for (int i = 0; i < 2; ++i) {
    period(d, {tpdo1(0x0637, 1024, 250)});
    EXPECT_EQ(d.feedback().tpdos, 0U) << "untrusted until confirmed";
  }
  d.on_sync();
  EXPECT_TRUE(d.on_frame(tpdo1(0x0637, 1024, 250), t));
  EXPECT_TRUE(d.on_frame(parse_frame("282#00100000"), t));  // velocity 4096 inc/s
  EXPECT_FALSE(d.on_frame(parse_frame("183#3706000400000000"), t));
  const Feedback& f = d.feedback();
  EXPECT_EQ(f.state, State::kOperationEnabled);
  EXPECT_NEAR(f.position_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_NEAR(f.velocity_rad_s, 2 * std::numbers::pi, 1e-12);
  EXPECT_DOUBLE_EQ(f.current_a, 0.5);
  EXPECT_EQ(f.tpdos, 1U);
  EXPECT_EQ(f.pending, 2U);
  d.on_sync();
  EXPECT_TRUE(d.on_frame(parse_frame("182#3706"), d.feedback().stamp));  // short: consumed, rejected
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kLength);
}

// A drive with neither current nor torque: its TPDO is statusword and position, 6 bytes; the
// current is unknown (NaN), never a zero that would read as a measurement.
TEST(CyclicDrive, a_drive_without_current_feedback_sends_six_bytes_and_no_current) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kNone);
  for (int i = 0; i < 3; ++i) period(d, {parse_frame("182#370600040000")});  // Operation Enabled at 1024
  EXPECT_NEAR(d.feedback().position_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_TRUE(std::isnan(d.feedback().current_a));
  EXPECT_TRUE(std::isnan(d.feedback().torque_nm));
  EXPECT_EQ(d.feedback().tpdos, 1U);
  period(d, {tpdo1(0x0637, 2048, 250)});  // 8 bytes: not this mapping
  EXPECT_EQ(d.feedback().tpdos, 1U);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kLength);
  EXPECT_NEAR(d.feedback().position_rad, std::numbers::pi / 2, 1e-12);
}

// The enabling chain, byte for byte: each state is acted on once two samples show it.
TEST(CyclicDrive, csp_holds_the_last_trusted_position_until_enabled_then_streams_the_setpoint) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  EXPECT_EQ(d.make_rpdo(1.0, t, out), CycleResult::kNoFeedback);
  EXPECT_EQ(format_frame(out), "202#020000000000");  // nothing known: Quick Stop (harmless when disabled)
  d.enable(t);
  for (int i = 0; i < 3; ++i) period(d, {tpdo1(0x0250, 1000, 0)});  // switch on disabled, at 1000 increments
  EXPECT_EQ(d.make_rpdo(1.0, t, out), CycleResult::kNotEnabled);
  EXPECT_EQ(format_frame(out), "202#0600E8030000");  // shutdown, target = the trusted position
  period(d, {tpdo1(0x0231, 1000, 0)}, t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0600E8030000");  // one sample is not yet a state
  period(d, {tpdo1(0x0231, 1000, 0)}, t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0700E8030000");  // switch on
  for (int i = 0; i < 2; ++i) period(d, {tpdo1(0x0233, 1000, 0)}, t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F00E8030000");  // enable operation
  for (int i = 0; i < 2; ++i) period(d, {tpdo1(0x0637, 1000, 0)}, t += 10ms);
  EXPECT_EQ(d.make_rpdo(std::numbers::pi, t, out), CycleResult::kOk);
  EXPECT_EQ(format_frame(out), "202#0F0000080000");  // half a turn: 2048
  EXPECT_EQ(d.enabler().status(), EnableStatus::kEnabled);
  EXPECT_EQ(d.make_rpdo(1e12, t, out), CycleResult::kSetpointOutOfRange);
  EXPECT_EQ(format_frame(out), "202#0F0000080000");  // the last target kept
  d.quick_stop();
  d.make_rpdo(std::numbers::pi, t, out);
  EXPECT_EQ(format_frame(out), "202#020000080000");  // quick stop: the drive ramps; the target holds the last one sent
  d.disable();
  for (int i = 0; i < 2; ++i) period(d, {tpdo1(0x0617, 2048, 0)}, t += 10ms);  // quick stop active
  d.make_rpdo(0.0, t, out);
  EXPECT_EQ(format_frame(out), "202#020000080000");  // disabling does not cut the quick stop short
  d.quick_stop_rested();
  d.make_rpdo(0.0, t, out);
  EXPECT_EQ(format_frame(out), "202#000000080000");  // at rest: Disable Voltage (12), towards Switch On Disabled
}

TEST(CyclicDrive, csv_sends_zero_velocity_until_enabled) {
  CyclicDrive d(2, StreamMode::kCsv, units(), CurrentFeedback::kTorque);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  for (int i = 0; i < 3; ++i) period(d, {tpdo1(0x0233, 5000, 100)});
  EXPECT_TRUE(std::isnan(d.feedback().current_a));
  EXPECT_DOUBLE_EQ(d.feedback().torque_nm, 0.05);
  d.enable(t);
  d.make_rpdo(10.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F0000000000");
  for (int i = 0; i < 2; ++i) period(d, {tpdo1(0x0637, 5000, 100)}, t += 10ms);
  EXPECT_EQ(d.make_rpdo(2 * std::numbers::pi, t, out), CycleResult::kOk);
  EXPECT_EQ(format_frame(out), "202#0F0000100000");  // one turn per second: 4096 inc/s
}

TEST(NewSetpointHandshake, raises_until_acknowledged_then_lowers_until_cleared) {
  NewSetpointHandshake h;
  EXPECT_EQ(h.step(0x0637), 0);
  h.request();
  EXPECT_EQ(h.step(0x0637), controlword::kNewSetpoint);
  EXPECT_EQ(h.step(0x0637), controlword::kNewSetpoint);
  EXPECT_EQ(h.step(0x1637), 0);  // acknowledged
  EXPECT_TRUE(h.busy());
  EXPECT_EQ(h.step(0x1637), 0);
  EXPECT_EQ(h.step(0x0637), 0);
  EXPECT_FALSE(h.busy());
  // A second request while bit 4 is still high for the first (a stop right after a move's start):
  // its own edge after the first's acknowledgement has come and gone.
  h.request();
  EXPECT_EQ(h.step(0x0637), controlword::kNewSetpoint);
  h.request();
  EXPECT_EQ(h.step(0x0637), controlword::kNewSetpoint);
  EXPECT_EQ(h.step(0x1637), 0);  // the first acknowledged
  EXPECT_TRUE(h.waiting());
  EXPECT_EQ(h.step(0x1637), 0);
  EXPECT_EQ(h.step(0x0637), controlword::kNewSetpoint);  // the second's edge
  EXPECT_EQ(h.step(0x1637), 0);
  EXPECT_EQ(h.step(0x0637), 0);
  EXPECT_FALSE(h.busy());
  EXPECT_EQ(h.acknowledged(), 3U);
}

// An enabled drive at 1000 increments, streaming; 100 increments a period is the most it can move.
CyclicDrive enabled_drive(CyclicDrive::TimePoint& t, StreamMode mode = StreamMode::kCsp) {
  CyclicDrive d(2, mode, units(), CurrentFeedback::kCurrent);
  d.set_max_step(100.0);
  d.set_feedback_timeout(10);
  canopen::Frame out;
  d.enable(t);
  for (const std::uint16_t sw :
       {std::uint16_t{0x0250}, std::uint16_t{0x0231}, std::uint16_t{0x0233}, std::uint16_t{0x0637}}) {
    for (int i = 0; i < 3; ++i) {
      period(d, {tpdo1(sw, 1000, 0)}, t += 10ms);
      d.make_rpdo(1000.0 / 651.8986469044033, t, out);
    }
  }
  return d;
}

// Profile position, byte for byte: the target goes out as the generator's end, bit 4 (with bit 5,
// taken at once) from the cycle it is asked for until the drive acknowledges (statusword bit 12),
// then low until the acknowledgement clears; a second request meanwhile waits for it to clear (the
// drive takes a set-point on the edge). A quick stop drops it; the hold stays the drive's sample.
TEST(CyclicDrive, profile_position_hands_the_target_over_with_the_new_set_point_handshake) {
  CyclicDrive::TimePoint t{};
  CyclicDrive d = enabled_drive(t, StreamMode::kPp);
  canopen::Frame out;
  const double target = 5000.0 / 651.8986469044033;  // 5000 increments (0x1388)
  ASSERT_EQ(d.make_rpdo(target, t, out), CycleResult::kOk);
  EXPECT_EQ(format_frame(out), "202#0F0088130000");  // no edge: the drive keeps its target
  d.new_setpoint();
  EXPECT_TRUE(d.setpoint_handshake().waiting());
  d.make_rpdo(target, t, out);
  EXPECT_EQ(format_frame(out), "202#3F0088130000");
  period(d, {tpdo1(0x0237, 1000, 0)}, t += 10ms);
  d.make_rpdo(target, t, out);
  EXPECT_EQ(format_frame(out), "202#3F0088130000");  // not yet acknowledged
  period(d, {tpdo1(0x1237, 1010, 0)}, t += 10ms);
  d.make_rpdo(target, t, out);
  EXPECT_EQ(format_frame(out), "202#0F0088130000");
  EXPECT_FALSE(d.setpoint_handshake().waiting());
  EXPECT_EQ(d.setpoint_handshake().acknowledged(), 1U);
  // The hold is where the drive is, not its generator's end.
  EXPECT_EQ(d.hold_increments(), 1010);
  // A new set-point while the acknowledgement is still high waits for it to clear.
  d.new_setpoint();
  period(d, {tpdo1(0x1237, 1030, 0)}, t += 10ms);
  d.make_rpdo(target, t, out);
  EXPECT_EQ(format_frame(out), "202#0F0088130000");
  EXPECT_TRUE(d.setpoint_handshake().waiting());
  period(d, {tpdo1(0x0237, 1060, 0)}, t += 10ms);
  d.make_rpdo(target, t, out);
  EXPECT_EQ(format_frame(out), "202#3F0088130000");
  // A quick stop drops the set-point: no edge after it.
  d.quick_stop();
  period(d, {tpdo1(0x0237, 1090, 0)}, t += 10ms);
  d.make_rpdo(target, t, out);
  EXPECT_EQ(out[0], 0x02);
  EXPECT_FALSE(d.setpoint_handshake().busy());
}

// A drive whose fixed RPDO carries the controlword alone (pp, the target by SDO): two bytes on its
// own COB-ID; a stop is Halt (bit 8), held until the next set-point takes it off in its RPDO.
TEST(CyclicDrive, profile_position_through_a_controlword_only_rpdo_halts_until_the_next_set_point) {
  PdoLayout layout;
  layout.fixed = true;
  layout.rpdo = 1;
  layout.tpdo = 3;
  layout.velocity_tpdo = 0;
  layout.rpdo_target = false;
  CyclicDrive d(2, StreamMode::kPp, units(), CurrentFeedback::kNone, layout);
  d.set_max_step(100.0);
  d.set_feedback_timeout(10);
  d.set_period_s(0.01);
  CyclicDrive::TimePoint t{};
  canopen::Frame out;
  auto tpdo3 = [](std::uint16_t sw, std::int32_t pos) {
    const auto p = static_cast<std::uint32_t>(pos);
    const std::array<std::uint8_t, 6> b{static_cast<std::uint8_t>(sw),      static_cast<std::uint8_t>(sw >> 8),
                                        static_cast<std::uint8_t>(p),       static_cast<std::uint8_t>(p >> 8),
                                        static_cast<std::uint8_t>(p >> 16), static_cast<std::uint8_t>(p >> 24)};
    return canopen::Frame::data(0x382, b);
  };
  d.enable(t);
  for (const std::uint16_t sw :
       {std::uint16_t{0x0250}, std::uint16_t{0x0231}, std::uint16_t{0x0233}, std::uint16_t{0x0637}}) {
    for (int i = 0; i < 3; ++i) {
      period(d, {tpdo3(sw, 1000)}, t += 10ms);
      d.make_rpdo(1.0, t, out);
    }
  }
  EXPECT_EQ(format_frame(out), "202#0F00");
  period(d, {tpdo3(0x0237, 1010)}, t += 10ms);
  period(d, {tpdo3(0x0237, 1020)}, t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_NEAR(d.feedback().velocity_rad_s, 10.0 / 651.8986469044033 / 0.01, 1e-9);  // from the position
  d.halt();
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F01");
  period(d, {tpdo3(0x0237, 1020)}, t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F01");
  d.new_setpoint();
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#3F00");
  EXPECT_FALSE(d.halted());
}

// Feedback is checked before it is used: a TPDO of the wrong length, a statusword CiA 402 does
// not define, a position further than the axis can move, or more TPDOs than SYNCs is counted and
// dropped; a state from one frame is not acted on; nothing received is sent back as the target.
TEST(CyclicDrive, implausible_feedback_is_rejected_and_never_becomes_a_target) {
  auto t = CyclicDrive::TimePoint{};
  CyclicDrive d = enabled_drive(t);
  canopen::Frame out;
  ASSERT_EQ(d.make_rpdo(1000.0 / 651.8986469044033, t, out), CycleResult::kOk);
  EXPECT_EQ(d.feedback().rejected, 0U);
  // A far-off position: rejected; the state and position stay the last trusted ones.
  period(d, {tpdo1(0x0637, 5'000'000, 0)});
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kPositionJump);
  EXPECT_EQ(d.feedback().enabled_jumps, 1U);
  EXPECT_EQ(d.feedback().position_increments, 1000);
  period(d, {tpdo1(0x0001, 1000, 0)});  // no CiA 402 pattern
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kStatusword);
  std::error_code ec;
  const std::array<std::uint8_t, 6> short_pdo{0x37, 0x06, 0xE8, 0x03, 0, 0};
  period(d, {canopen::Frame::data(canopen::cob::tpdo(1, 2), short_pdo, canopen::IdFormat::kStandard, ec)});
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kLength);
  EXPECT_EQ(d.feedback().rejected, 3U);
  // One frame saying Switch On Disabled: not acted on; the next sample contradicts it: garbage.
  period(d, {tpdo1(0x0250, 1010, 0)});
  EXPECT_EQ(d.feedback().state, State::kOperationEnabled);
  d.make_rpdo(1000.0 / 651.8986469044033, t, out);
  EXPECT_EQ(format_frame(out), "202#0F00E8030000");  // still enable operation, the planned target
  period(d, {tpdo1(0x0637, 1000, 0)});
  EXPECT_EQ(d.feedback().garbage_states, 1U);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kUnconfirmedState);
  // One TPDO more than the SYNCs asked for (a host that delayed an answer): dropped, forgotten.
  period(d, {tpdo1(0x0637, 1000, 0), tpdo1(0x0637, 1001, 0)});
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kExtraTpdo);
  EXPECT_EQ(d.feedback().second_source, 0U);
  for (int i = 0; i < 10; ++i) period(d, {tpdo1(0x0637, 1000, 0)});
  EXPECT_EQ(d.feedback().second_source, 0U);
  // Two TPDOs for every SYNC, as a second node with this id sends: a second source within 4 SYNCs.
  for (int i = 0; i < 4; ++i) period(d, {tpdo1(0x0637, 1000, 0), tpdo1(0x0637, 1000, 0)});
  EXPECT_EQ(d.feedback().second_source, 1U);
  // Enabled, a jump is never a new origin, however often it agrees with itself.
  for (int i = 0; i < 5; ++i) period(d, {tpdo1(0x0637, 900'000, 0)});
  EXPECT_EQ(d.feedback().position_jumps, 0U);
  EXPECT_EQ(d.feedback().position_increments, 1000);
  EXPECT_EQ(d.hold_increments(), 1000);
}

// A drive that answers SYNCs late, all at once (an emulator starved by its host, a USB
// adapter's batch): as many answers as SYNCs went out within its feedback timeout are its own,
// not a second source; beyond at least 16 of them, the rest are extra TPDOs.
TEST(CyclicDrive, late_answers_within_the_feedback_timeout_are_not_a_second_source) {
  for (const unsigned timeout : {10U, 60U}) {
    SCOPED_TRACE(timeout);
    auto t = CyclicDrive::TimePoint{};
    CyclicDrive d = enabled_drive(t);
    d.set_feedback_timeout(timeout);
    for (int i = 0; i < 40; ++i) d.on_sync();
    for (int i = 0; i < 40; ++i) d.on_frame(tpdo1(0x0637, 1000 + i, 0), t);
    if (timeout == 60) {
      EXPECT_EQ(d.feedback().second_source, 0U);
      EXPECT_EQ(d.feedback().losses, 0U);
      EXPECT_TRUE(d.trusted());
      EXPECT_EQ(d.feedback().position_increments, 1039);
    } else {
      EXPECT_EQ(d.feedback().losses, 1U);         // 40 periods without a sample: lost at 10
      EXPECT_GE(d.feedback().second_source, 1U);  // 24 answers beyond the 16 the credit allows
    }
  }
}

// A drive that truly moved without a boot-up or a homing (pushed by hand, say) is not taken at
// its word: its samples are rejected until the feedback is lost, then found again from agreeing
// samples, but only once it can have got there in the time since its last trusted sample.
TEST(CyclicDrive, a_disabled_drive_that_moved_is_found_again_only_where_it_can_have_got_to) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  d.set_max_step(100.0);
  d.set_feedback_timeout(10);
  for (int i = 0; i < 3; ++i) period(d, {tpdo1(0x0250, 1000, 0)});
  int periods = 0;
  for (; periods < 100 && !(d.trusted() && d.feedback().position_increments == 6000); ++periods) {
    period(d, {tpdo1(0x0250, 6000, 0)});
    if (periods < 10) {
      EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kPositionJump);
    }
  }
  EXPECT_EQ(d.feedback().enabled_jumps, 0U);  // no power: not a fault
  EXPECT_EQ(d.feedback().losses, 1U);
  EXPECT_EQ(d.reaction(), Reaction::kNone);  // nothing to stop
  EXPECT_GT(d.trust().counts().far_chains, 0U);
  EXPECT_GE(periods, 50);  // 5000 increments at 100 a period
  EXPECT_LE(periods, 53);
  EXPECT_EQ(d.hold_increments(), 6000);
}

// Samples gone for the timeout while the drive is enabled: the feedback is lost, the drive is
// quick-stopped (never Disable Voltage), and what comes next must confirm itself again.
TEST(CyclicDrive, lost_feedback_quick_stops_and_must_be_confirmed_again) {
  auto t = CyclicDrive::TimePoint{};
  CyclicDrive d = enabled_drive(t);
  canopen::Frame out;
  for (int i = 0; i < 10; ++i) period(d, {});
  EXPECT_EQ(d.feedback().losses, 0U);
  period(d, {});
  EXPECT_EQ(d.feedback().losses, 1U);
  EXPECT_FALSE(d.trusted());
  d.make_rpdo(3.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0200E8030000");  // quick stop, the last target
  for (int i = 0; i < 2; ++i) period(d, {tpdo1(0x0617, 1050, 0)});
  EXPECT_FALSE(d.trusted());
  period(d, {tpdo1(0x0617, 1050, 0)});
  EXPECT_TRUE(d.trusted());
  EXPECT_EQ(d.feedback().state, State::kQuickStopActive);
  d.make_rpdo(3.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0200E8030000");  // the quick stop goes on until the master saw it rest
}

// Enabling a turning motor (two agreeing steps): the target moves on with it, two periods
// ahead of its last sample, instead of stopping it dead on the hold.
TEST(CyclicDrive, enabling_a_turning_motor_enables_it_into_its_motion) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  d.set_max_step(100.0);
  d.set_turning_step(5.0, 0.01);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  d.enable(t);
  std::int32_t p = 0;
  for (const std::uint16_t sw : {std::uint16_t{0x0250}, std::uint16_t{0x0231}, std::uint16_t{0x0233}}) {
    for (int i = 0; i < 3; ++i) {
      period(d, {tpdo1(sw, p += 20, 0)}, t += 10ms);
      d.make_rpdo(0.0, t, out);
    }
  }
  EXPECT_EQ(d.coast_step(), 20.0);
  EXPECT_EQ(format_frame(out), "202#0F00DC000000");  // enable operation, target 180 + 2 x 20
  period(d, {tpdo1(0x0637, p += 20, 0)}, t += 10ms);
  d.make_rpdo(0.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F00F0000000");  // 180 + 3 x 20 (200 not yet trusted): with the motor
}

TEST(CyclicDrive, a_reset_forgets_the_drive_until_fresh_samples_confirm_each_other) {
  auto t = CyclicDrive::TimePoint{};
  CyclicDrive d = enabled_drive(t);
  canopen::Frame out;
  EXPECT_EQ(d.make_rpdo(1000.0 / 651.8986469044033, t, out), CycleResult::kOk);
  d.reset();  // a boot-up
  EXPECT_EQ(d.make_rpdo(0.0, t, out), CycleResult::kNoFeedback);
  EXPECT_EQ(format_frame(out), "202#0200E8030000");  // quick stop (a fake boot-up must not let it coast)
  EXPECT_FALSE(d.hold_captured());
  // A PDO before jouled started the booted node: another node's.
  period(d, {tpdo1(0x0250, 0, 0)});
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kBeforeStart);
  EXPECT_EQ(d.feedback().second_source, 1U);
  d.started();
  // Powered before jouled enabled it: another node answers as this one.
  period(d, {tpdo1(0x0637, 0, 0)});
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kPoweredAfterBoot);
  EXPECT_EQ(d.feedback().second_source, 2U);
  d.enable(t);
  for (int i = 0; i < 25; ++i) period(d, {});                    // the two answered: a while with one only
  for (int i = 0; i < 3; ++i) period(d, {tpdo1(0x0250, 0, 0)});  // counts from 0: a new origin, no jump
  EXPECT_TRUE(d.hold_captured());
  EXPECT_EQ(d.hold_increments(), 0);
}

}  // namespace
}  // namespace joule::drives
