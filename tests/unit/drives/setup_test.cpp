// SPDX-License-Identifier: Apache-2.0
// Drive setup: the checks and the SDO writes, against a scripted node.
#include "joule/drives/setup.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>

#include "scripted_sdo_node.hpp"

namespace joule::drives {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using Objects = std::map<joule::testing::ScriptedSdoNode::Key, std::vector<std::uint8_t>>;

Objects drive_objects(std::uint32_t modes = 0x00000385) {
  return {{{0x1000, 0}, {0x92, 0x01, 0x02, 0x00}},
          {{0x6502, 0}, {static_cast<std::uint8_t>(modes), static_cast<std::uint8_t>(modes >> 8), 0, 0}},
          {{0x6075, 0}, {0xB8, 0x0B, 0x00, 0x00}},  // 3000 mA
          {{0x6078, 0}, {0x00, 0x00}}};
}

TEST(DriveSetup, interpolation_period_in_milliseconds_where_it_can_be) {
  EXPECT_EQ(interpolation_period(10ms), (std::pair<std::uint8_t, std::int8_t>{10, -3}));
  EXPECT_EQ(interpolation_period(1ms), (std::pair<std::uint8_t, std::int8_t>{1, -3}));
  EXPECT_EQ(interpolation_period(2500us), (std::pair<std::uint8_t, std::int8_t>{25, -4}));
  EXPECT_EQ(interpolation_period(250us), (std::pair<std::uint8_t, std::int8_t>{25, -5}));
  EXPECT_EQ(interpolation_period(std::chrono::microseconds{500'000}), (std::pair<std::uint8_t, std::int8_t>{50, -2}));
  EXPECT_EQ(interpolation_period(std::chrono::microseconds{1'000'000}),
            (std::pair<std::uint8_t, std::int8_t>{100, -2}));
  EXPECT_THROW(interpolation_period(0us), std::invalid_argument);
  EXPECT_THROW(interpolation_period(std::chrono::microseconds{300'500}), std::invalid_argument);
}

TEST(DriveSetup, csp_maps_target_position_and_streams_current) {
  DriveSetupConfig c;
  c.node = 2;
  const auto r = cycle_rpdo(c);
  EXPECT_EQ(r.mapping.entries()[1].index, od::kTargetPosition);
  c.mode = StreamMode::kCsv;
  EXPECT_EQ(cycle_rpdo(c).mapping.entries()[1].index, od::kTargetVelocity);
  EXPECT_EQ(cycle_tpdo(c, CurrentFeedback::kCurrent).mapping.entries()[2].index, od::kCurrentActualValue);
  EXPECT_EQ(cycle_tpdo(c, CurrentFeedback::kTorque).mapping.entries()[2].index, od::kTorqueActualValue);
  EXPECT_EQ(cycle_tpdo(c, CurrentFeedback::kNone).mapping.entries().size(), 2U);  // statusword, position
}

TEST(DriveSetup, a_csp_drive_is_checked_then_configured_in_order) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  joule::testing::ScriptedSdoNode node(net, 2, drive_objects());
  DriveSetupConfig c;
  c.node = 2;
  c.sync_period = 10ms;
  c.heartbeat = 100ms;
  const DriveInfo info = setup_drive(*master, c);
  EXPECT_EQ(info.device_type, 0x00020192U);
  EXPECT_EQ(info.rated_current_ma, 3000U);
  EXPECT_TRUE(info.has_current_actual);
  const auto req = node.requests();
  ASSERT_GE(req.size(), 4U);
  EXPECT_EQ(std::vector<std::string>(req.begin(), req.begin() + 4),
            (std::vector<std::string>{"602#4000100000000000", "602#4002650000000000", "602#4075600000000000",
                                      "602#4078600000000000"}));
  EXPECT_EQ(node.object(0x1600, 1), (std::vector<std::uint8_t>{0x10, 0x00, 0x40, 0x60}));
  EXPECT_EQ(node.object(0x1600, 2), (std::vector<std::uint8_t>{0x20, 0x00, 0x7A, 0x60}));
  EXPECT_EQ(node.object(0x1A00, 3), (std::vector<std::uint8_t>{0x10, 0x00, 0x78, 0x60}));
  EXPECT_EQ(node.object(0x1A01, 1), (std::vector<std::uint8_t>{0x20, 0x00, 0x6C, 0x60}));
  EXPECT_EQ(node.object(0x60C2, 1), (std::vector<std::uint8_t>{10}));
  EXPECT_EQ(node.object(0x60C2, 2), (std::vector<std::uint8_t>{0xFD}));  // -3
  EXPECT_EQ(node.object(0x6060, 0), (std::vector<std::uint8_t>{8}));
  EXPECT_EQ(node.object(0x1017, 0), (std::vector<std::uint8_t>{100, 0}));
  EXPECT_EQ(node.object(0x1400, 1), (std::vector<std::uint8_t>{0x02, 0x02, 0x00, 0x00}));  // valid again
  // The heartbeat is the last write; then jouled asks whether the drive has a quick stop (this
  // one has no 0x605A: a fault it detects disables the voltage instead).
  ASSERT_GE(req.size(), 2U);
  EXPECT_EQ(req[req.size() - 2], "602#2B17100064000000");
  EXPECT_EQ(req.back(), "602#405A600000000000");
  EXPECT_FALSE(info.quick_stop);
}

// The quick stop and jouled's brake output, byte for byte: 0x6085, 0x605A, then 0x60FE's mask
// before its output (the brake engaged until jouled releases it).
TEST(DriveSetup, the_quick_stop_and_the_brake_output_are_written_after_the_mapping) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  joule::testing::ScriptedSdoNode node(net, 2, drive_objects());
  DriveSetupConfig c;
  c.node = 2;
  c.quick_stop_deceleration = 0x00123456;
  c.quick_stop_option = 6;
  c.brake_output = true;
  setup_drive(*master, c);
  const auto req = node.requests();
  auto at = [&](const std::string& frame) { return std::find(req.begin(), req.end(), frame) - req.begin(); };
  const auto decel = at("602#2385600056341200"), option = at("602#2B5A600006000000");
  const auto mask = at("602#23FE600201000000"), output = at("602#23FE600101000000");
  ASSERT_LT(static_cast<std::size_t>(output), req.size()) << "0x60FE:01 was not written";
  EXPECT_LT(decel, option);
  EXPECT_LT(option, mask);
  EXPECT_LT(mask, output);
  EXPECT_LT(at("602#2B1710006400000"
               "0"),
            decel)
      << "after the heartbeat";
  DriveSetupConfig plain;
  plain.node = 2;
  for (const auto& w : setup_writes(plain, CurrentFeedback::kCurrent)) {
    EXPECT_NE(w.index, od::kQuickStopOptionCode) << "unset: the drive's own";
    EXPECT_NE(w.index, od::kDigitalOutputs);
  }
}

// The drive's own following-error window (0x6065) where jouled is given one, byte for byte; a
// drive whose window is fixed (read-only) or absent is set up all the same, with jouled's check alone.
TEST(DriveSetup, the_following_error_window_is_written_where_the_drive_takes_it) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  DriveSetupConfig c;
  c.node = 2;
  c.following_error_window = 0x00054321;
  {
    joule::testing::ScriptedSdoNode node(net, 2, drive_objects());
    const DriveInfo info = setup_drive(*master, c);
    const auto req = node.requests();
    EXPECT_NE(std::find(req.begin(), req.end(), "602#2365600021430500"), req.end());
    EXPECT_TRUE(info.following_error_window);
  }
  {
    joule::testing::ScriptedSdoNode node(net, 2, drive_objects());
    node.make_read_only(0x6065, 0);
    DriveInfo info;
    ASSERT_NO_THROW(info = setup_drive(*master, c));
    EXPECT_FALSE(info.following_error_window);
    EXPECT_EQ(node.requests().back(), "602#405A600000000000");  // and the setup went on after it
  }
  DriveSetupConfig plain;
  for (const auto& w : setup_writes(plain, CurrentFeedback::kCurrent))
    EXPECT_NE(w.index, od::kFollowingErrorWindow) << "unset: the drive's own";
}

// Homing: the parameters after the mapping, byte for byte; a drive without homing mode refused.
TEST(DriveSetup, homing_parameters_are_written_and_a_drive_without_homing_mode_is_refused) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  DriveSetupConfig c;
  c.node = 2;
  HomingSetup h;
  h.method = 19;
  h.speed_search = 0x00010000;
  h.speed_zero = 0x00001000;
  h.acceleration = 0x00200000;
  h.offset = -256;
  c.homing = h;
  {
    joule::testing::ScriptedSdoNode node(net, 2, drive_objects(0x000003A5));  // with homing (bit 5)
    setup_drive(*master, c);
    const auto req = node.requests();
    for (const char* f : {"602#2F98600013000000", "602#2399600100000100", "602#2399600200100000",
                          "602#239A600000002000", "602#237C600000FFFFFF"}) {
      EXPECT_NE(std::find(req.begin(), req.end(), f), req.end()) << f;
    }
  }
  c.homing->offset = 0;  // not written: a drive without 0x607C homes with offset 0
  for (const auto& w : setup_writes(c, CurrentFeedback::kCurrent)) EXPECT_NE(w.index, od::kHomeOffset);
  joule::testing::ScriptedSdoNode csp_only(net, 3, drive_objects(0x00000180));  // csp and csv
  c.node = 3;
  try {
    setup_drive(*master, c);
    FAIL();
  } catch (const DriveSetupError& e) {
    EXPECT_THAT(e.what(), HasSubstr("node 3 does not support homing mode (0x6502 bit 5)"));
  }
}

// A drive that offers less: without 0x6075 the configured rated current is taken, and without
// one configured the refusal says what to set.
TEST(DriveSetup, a_drive_without_0x6075_takes_the_configured_rated_current) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  Objects objects = drive_objects();
  objects.erase({0x6075, 0});
  joule::testing::ScriptedSdoNode node(net, 2, objects);
  DriveSetupConfig c;
  c.node = 2;
  try {
    setup_drive(*master, c);
    ADD_FAILURE() << "accepted without a rated current";
  } catch (const DriveSetupError& e) {
    EXPECT_THAT(e.what(), HasSubstr("0x6075:00"));
    EXPECT_THAT(e.what(), HasSubstr("set motor.rated_current"));
  }
  c.rated_current_ma = 2500;
  const DriveInfo info = setup_drive(*master, c);
  EXPECT_EQ(info.rated_current_ma, 2500U);
  EXPECT_FALSE(info.has_rated_current);
}

TEST(DriveSetup, a_drive_without_0x6078_streams_torque_instead) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  auto objects = drive_objects();
  objects.erase({0x6078, 0});
  objects[{0x6077, 0}] = {0x00, 0x00};
  joule::testing::ScriptedSdoNode node(net, 3, objects);
  DriveSetupConfig c;
  c.node = 3;
  const DriveInfo info = setup_drive(*master, c);
  EXPECT_FALSE(info.has_current_actual);
  EXPECT_EQ(info.current_feedback, CurrentFeedback::kTorque);
  EXPECT_EQ(node.object(0x1A00, 3), (std::vector<std::uint8_t>{0x10, 0x00, 0x77, 0x60}));
}

// A drive with neither current nor torque actual value (as a widely used open-source mock drive
// is): set up all the same, its first TPDO without them.
TEST(DriveSetup, a_drive_with_neither_current_nor_torque_is_set_up_without_them) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  auto objects = drive_objects();
  objects.erase({0x6078, 0});
  objects.erase({0x6077, 0});
  joule::testing::ScriptedSdoNode node(net, 3, objects);
  DriveSetupConfig c;
  c.node = 3;
  const DriveInfo info = setup_drive(*master, c);
  EXPECT_EQ(info.current_feedback, CurrentFeedback::kNone);
  EXPECT_EQ(node.object(0x1A00, 0), (std::vector<std::uint8_t>{0x02}));
  EXPECT_EQ(node.object(0x1A00, 2), (std::vector<std::uint8_t>{0x20, 0x00, 0x64, 0x60}));
}

TEST(DriveSetup, a_node_that_is_not_a_402_drive_or_lacks_the_mode_is_refused_by_name) {
  canopen::LoopbackNetwork net;
  auto master = net.connect("master");
  {
    auto objects = drive_objects();
    objects[{0x1000, 0}] = {0x91, 0x01, 0x00, 0x00};
    joule::testing::ScriptedSdoNode node(net, 4, objects);
    DriveSetupConfig c;
    c.node = 4;
    try {
      setup_drive(*master, c);
      FAIL();
    } catch (const DriveSetupError& e) {
      EXPECT_THAT(e.what(), HasSubstr("node 4 is not a CiA 402 drive (0x1000 = 0x00000191, profile 401)"));
    }
  }
  {
    joule::testing::ScriptedSdoNode node(net, 5, drive_objects(0x00000005));  // pp and pv only
    DriveSetupConfig c;
    c.node = 5;
    c.mode = StreamMode::kCsv;
    try {
      setup_drive(*master, c);
      FAIL();
    } catch (const DriveSetupError& e) {
      EXPECT_THAT(e.what(), HasSubstr("node 5 does not support cyclic synchronous velocity (csv)"));
      EXPECT_THAT(e.what(), HasSubstr("profile position (pp), profile velocity (pv)"));
    }
  }
  {
    auto objects = drive_objects();
    objects.erase({0x6075, 0});
    joule::testing::ScriptedSdoNode node(net, 6, objects);
    DriveSetupConfig c;
    c.node = 6;
    try {
      setup_drive(*master, c);
      FAIL();
    } catch (const DriveSetupError& e) {
      EXPECT_THAT(e.what(), HasSubstr("node 6: reading the motor rated current 0x6075:00: SDO abort 0x06020000"));
    }
  }
}

}  // namespace
}  // namespace joule::drives
