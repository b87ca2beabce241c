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

TEST(CyclicDrive, decodes_feedback_into_si_units) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  const auto t = CyclicDrive::TimePoint{};
  EXPECT_TRUE(d.on_frame(tpdo1(0x0637, 1024, 250), t));
  EXPECT_TRUE(d.on_frame(parse_frame("282#00100000"), t));  // velocity 4096 inc/s
  EXPECT_FALSE(d.on_frame(parse_frame("183#3706000400000000"), t));
  EXPECT_TRUE(d.on_frame(parse_frame("182#3706"), t));  // short: consumed, ignored
  const Feedback& f = d.feedback();
  EXPECT_EQ(f.state, State::kOperationEnabled);
  EXPECT_NEAR(f.position_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_NEAR(f.velocity_rad_s, 2 * std::numbers::pi, 1e-12);
  EXPECT_DOUBLE_EQ(f.current_a, 0.5);
  EXPECT_EQ(f.tpdos, 1U);
}

// A drive with neither current nor torque: its TPDO is statusword and position, 6 bytes; the
// current is unknown (NaN), never a zero that would read as a measurement.
TEST(CyclicDrive, a_drive_without_current_feedback_sends_six_bytes_and_no_current) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kNone);
  const auto t = CyclicDrive::TimePoint{};
  EXPECT_TRUE(d.on_frame(parse_frame("182#370600040000"), t));  // Operation Enabled at 1024
  EXPECT_NEAR(d.feedback().position_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_TRUE(std::isnan(d.feedback().current_a));
  EXPECT_TRUE(std::isnan(d.feedback().torque_nm));
  EXPECT_EQ(d.feedback().tpdos, 1U);
  EXPECT_TRUE(d.on_frame(tpdo1(0x0637, 2048, 250), t));  // 8 bytes: not this mapping
  EXPECT_EQ(d.feedback().tpdos, 1U);
  EXPECT_NEAR(d.feedback().position_rad, std::numbers::pi / 2, 1e-12);
}

TEST(CyclicDrive, csp_holds_the_actual_position_until_enabled_then_streams_the_setpoint) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  EXPECT_EQ(d.make_rpdo(1.0, t, out), CycleResult::kNoFeedback);
  EXPECT_EQ(format_frame(out), "202#000000000000");
  d.enable(t);
  d.on_frame(tpdo1(0x0250, 1000, 0), t);  // switch on disabled, at 1000 increments
  EXPECT_EQ(d.make_rpdo(1.0, t, out), CycleResult::kNotEnabled);
  EXPECT_EQ(format_frame(out), "202#0600E8030000");  // shutdown, target = actual
  d.on_frame(tpdo1(0x0231, 1000, 0), t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0700E8030000");  // switch on
  d.on_frame(tpdo1(0x0233, 1000, 0), t += 10ms);
  d.make_rpdo(1.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F00E8030000");  // enable operation
  d.on_frame(tpdo1(0x0637, 1000, 0), t += 10ms);
  EXPECT_EQ(d.make_rpdo(std::numbers::pi, t, out), CycleResult::kOk);
  EXPECT_EQ(format_frame(out), "202#0F0000080000");  // half a turn: 2048
  EXPECT_EQ(d.enabler().status(), EnableStatus::kEnabled);
  EXPECT_EQ(d.make_rpdo(1e12, t, out), CycleResult::kSetpointOutOfRange);
  EXPECT_EQ(format_frame(out), "202#0F0000080000");  // the last target kept
  d.quick_stop();
  d.make_rpdo(std::numbers::pi, t, out);
  EXPECT_EQ(format_frame(out), "202#020000080000");  // quick stop: the drive ramps; the target holds the last one sent
  d.disable();
  d.on_frame(tpdo1(0x0637, 2048, 0), t += 10ms);
  d.make_rpdo(0.0, t, out);
  EXPECT_EQ(format_frame(out), "202#070000080000");  // disable operation first
}

TEST(CyclicDrive, csv_sends_zero_velocity_until_enabled) {
  CyclicDrive d(2, StreamMode::kCsv, units(), CurrentFeedback::kTorque);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  d.on_frame(tpdo1(0x0233, 5000, 100), t);
  EXPECT_TRUE(std::isnan(d.feedback().current_a));
  EXPECT_DOUBLE_EQ(d.feedback().torque_nm, 0.05);
  d.enable(t);
  d.make_rpdo(10.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0F0000000000");
  d.on_frame(tpdo1(0x0637, 5000, 100), t += 10ms);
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
}

// Feedback is checked before it is used: a TPDO of the wrong length, a statusword CiA 402 does
// not define, a state change its state machine does not have, or a position further than the
// axis can move is counted and dropped; nothing received is ever sent back as the target.
TEST(CyclicDrive, implausible_feedback_is_rejected_and_never_becomes_a_target) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  d.set_max_step(100.0);  // increments per period
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  d.enable(t);
  d.on_frame(tpdo1(0x0250, 1000, 0), t);
  d.make_rpdo(0.0, t, out);
  d.on_frame(tpdo1(0x0231, 1000, 0), t);
  d.make_rpdo(0.0, t, out);
  d.on_frame(tpdo1(0x0233, 1000, 0), t);
  d.make_rpdo(0.0, t, out);
  d.on_frame(tpdo1(0x0637, 1000, 0), t);
  ASSERT_EQ(d.make_rpdo(1000.0 / 651.8986469044033, t, out), CycleResult::kOk);  // 1000 increments = the hold
  EXPECT_EQ(d.feedback().rejected, 0U);
  // A far-off position: rejected; the state and position stay the last good ones.
  d.on_frame(tpdo1(0x0637, 5'000'000, 0), t);
  EXPECT_EQ(d.feedback().rejected, 1U);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kPositionJump);
  EXPECT_EQ(d.feedback().position_increments, 1000);
  // Operation Enabled → Not Ready To Switch On does not exist; 0x0001 is no CiA 402 pattern.
  d.on_frame(tpdo1(0x0200, 1000, 0), t);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kTransition);
  d.on_frame(tpdo1(0x0001, 1000, 0), t);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kStatusword);
  std::error_code ec;
  const std::array<std::uint8_t, 6> short_pdo{0x37, 0x06, 0xE8, 0x03, 0, 0};
  d.on_frame(canopen::Frame::data(canopen::cob::tpdo(1, 2), short_pdo, canopen::IdFormat::kStandard, ec), t);
  EXPECT_EQ(d.feedback().last_fault, FeedbackFault::kLength);
  EXPECT_EQ(d.feedback().rejected, 4U);
  EXPECT_EQ(d.feedback().state, State::kOperationEnabled);
  // A fault in between (garbage saying "Switch On Disabled" is plausible): the target is the
  // last one sent, not the sample.
  d.on_frame(tpdo1(0x0250, 1010, 0), t);
  d.make_rpdo(0.0, t, out);
  EXPECT_EQ(format_frame(out), "202#0000E8030000");  // the drive left Operation Enabled: target the held 1000
  // A drive that truly moved (three agreeing samples at a new origin) is accepted and counted.
  for (int i = 0; i < 3; ++i) d.on_frame(tpdo1(0x0250, 900'000 + i, 0), t);
  EXPECT_EQ(d.feedback().position_jumps, 1U);
  EXPECT_EQ(d.feedback().position_increments, 900'002);
}

TEST(CyclicDrive, a_reset_forgets_the_drive_until_a_fresh_sample) {
  CyclicDrive d(2, StreamMode::kCsp, units(), CurrentFeedback::kCurrent);
  auto t = CyclicDrive::TimePoint{};
  canopen::Frame out;
  d.enable(t);
  d.on_frame(tpdo1(0x0637, 1000, 0), t);
  EXPECT_EQ(d.make_rpdo(1000.0 / 651.8986469044033, t, out), CycleResult::kOk);
  d.reset();  // a boot-up
  EXPECT_EQ(d.make_rpdo(0.0, t, out), CycleResult::kNoFeedback);
  EXPECT_EQ(format_frame(out), "202#0000E8030000");  // disable voltage; the target the last held
  EXPECT_FALSE(d.hold_captured());
  d.enable(t);
  d.on_frame(tpdo1(0x0250, 0, 0), t);  // after the boot the drive counts from 0: a new origin, no jump
  EXPECT_TRUE(d.hold_captured());
  EXPECT_EQ(d.hold_increments(), 0);
  EXPECT_EQ(d.feedback().rejected, 0U);
}

}  // namespace
}  // namespace joule::drives
