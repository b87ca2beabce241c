// SPDX-License-Identifier: Apache-2.0
// NMT master, heartbeat consumer, SYNC producer and EMCY decoding, byte for byte, with an
// injected clock.
#include "joule/canopen/nmt.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/loopback_bus.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;

struct Recorder final : NmtListener {
  std::vector<std::string> events;
  void OnBoot(NodeId n) noexcept override { events.push_back("boot " + std::to_string(n)); }
  void OnState(NodeId n, NmtState s) noexcept override {
    events.push_back("state " + std::to_string(n) + " " + std::string(to_string(s)));
  }
  void OnHeartbeatLost(NodeId n) noexcept override { events.push_back("lost " + std::to_string(n)); }
  void OnHeartbeatRecovered(NodeId n) noexcept override { events.push_back("recovered " + std::to_string(n)); }
};

class NmtTest : public ::testing::Test {
 protected:
  LoopbackNetwork net;
  std::unique_ptr<LoopbackBus> master_bus = net.connect();
  std::unique_ptr<LoopbackBus> wire = net.connect();
  Recorder recorder;
  NmtMaster nmt{*master_bus, &recorder};
  NmtMaster::TimePoint t{};

  std::string sent() {
    ReceivedFrame r;
    std::error_code ec;
    return wire->receive(r, ec) ? format_frame(r.frame) : "(nothing)";
  }
};

TEST_F(NmtTest, module_control_commands_are_byte_exact) {
  ASSERT_FALSE(nmt.command(NmtCommand::kStart, 2));
  EXPECT_EQ(sent(), "000#0102");
  ASSERT_FALSE(nmt.command(NmtCommand::kStop, 0));
  EXPECT_EQ(sent(), "000#0200");
  ASSERT_FALSE(nmt.command(NmtCommand::kEnterPreOperational, 127));
  EXPECT_EQ(sent(), "000#807F");
  ASSERT_FALSE(nmt.command(NmtCommand::kResetNode, 3));
  EXPECT_EQ(sent(), "000#8103");
  ASSERT_FALSE(nmt.command(NmtCommand::kResetCommunication, 0));
  EXPECT_EQ(sent(), "000#8200");
  EXPECT_EQ(nmt.command(NmtCommand::kStart, 128), std::errc::invalid_argument);
}

TEST_F(NmtTest, states_follow_boot_up_and_heartbeats) {
  nmt.watch(2, 100ms);
  EXPECT_FALSE(nmt.state(2));
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#00"), t));
  EXPECT_EQ(nmt.state(2), NmtState::kBootUp);
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#7F"), t + 50ms));
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#7F"), t + 100ms));
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#05"), t + 150ms));
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#85"), t + 200ms));  // node guarding toggle bit ignored
  EXPECT_EQ(nmt.state(2), NmtState::kOperational);
  EXPECT_EQ(recorder.events,
            (std::vector<std::string>{"boot 2", "state 2 boot-up", "state 2 pre-operational", "state 2 operational"}));
  EXPECT_EQ(nmt.stats().boot_ups, 1U);
  EXPECT_EQ(nmt.stats().heartbeats, 4U);
}

TEST_F(NmtTest, heartbeat_loss_and_recovery_with_an_injected_clock) {
  nmt.watch(2, 100ms);
  nmt.watch(3, 0ms);  // state only, never timed
  nmt.on_frame(parse_frame("702#05"), t);
  nmt.on_frame(parse_frame("703#05"), t);
  nmt.poll(t + 100ms);
  EXPECT_FALSE(nmt.heartbeat_lost(2));
  nmt.poll(t + 101ms);
  EXPECT_TRUE(nmt.heartbeat_lost(2));
  nmt.poll(t + 500ms);  // reported once
  EXPECT_FALSE(nmt.heartbeat_lost(3));
  nmt.on_frame(parse_frame("702#05"), t + 600ms);
  EXPECT_FALSE(nmt.heartbeat_lost(2));
  const std::vector<std::string> tail(recorder.events.end() - 2, recorder.events.end());
  EXPECT_EQ(tail, (std::vector<std::string>{"lost 2", "recovered 2"}));
  EXPECT_EQ(std::count(recorder.events.begin(), recorder.events.end(), "lost 2"), 1);
}

TEST_F(NmtTest, bad_and_unknown_heartbeats_are_counted_and_ignored) {
  nmt.watch(2, 100ms);
  EXPECT_TRUE(nmt.on_frame(parse_frame("705#05"), t));    // node 5 is not watched
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#0500"), t));  // DLC 2
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#"), t));      // DLC 0
  EXPECT_TRUE(nmt.on_frame(parse_frame("702#33"), t));    // no such state
  EXPECT_FALSE(nmt.on_frame(parse_frame("700#05"), t));   // 0x700 is no node
  EXPECT_FALSE(nmt.on_frame(parse_frame("582#05"), t));
  EXPECT_FALSE(nmt.on_frame(parse_frame("702#R1"), t));  // a node guarding request is not a heartbeat
  EXPECT_EQ(nmt.stats().unknown_nodes, 1U);
  EXPECT_EQ(nmt.stats().bad_frames, 3U);
  EXPECT_FALSE(nmt.state(2));
  EXPECT_TRUE(recorder.events.empty());
}

TEST(SyncProducer, without_a_counter_the_frame_is_empty) {
  SyncProducer sync;
  EXPECT_EQ(format_frame(sync.next()), "080#");
  EXPECT_EQ(format_frame(sync.next()), "080#");
}

TEST(SyncProducer, the_counter_runs_from_1_to_the_overflow_value) {
  SyncProducer sync(3);
  std::vector<std::string> frames;
  for (int i = 0; i < 7; ++i) frames.push_back(format_frame(sync.next()));
  EXPECT_EQ(frames, (std::vector<std::string>{"080#01", "080#02", "080#03", "080#01", "080#02", "080#03", "080#01"}));
}

TEST(Emcy, decodes_code_register_and_manufacturer_data_with_names) {
  const auto e = decode_emcy(parse_frame("082#1186210102030405"));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->node, 2);
  EXPECT_EQ(e->error_code, 0x8611);
  EXPECT_EQ(e->error_register, 0x21);
  EXPECT_EQ(describe(*e), "node 2: EMCY 0x8611 Following error, error register 0x21, manufacturer 01 02 03 04 05");
  EXPECT_STREQ(error_code_name(0x2310), "Continuous over-current");
  EXPECT_STREQ(error_code_name(0x2311), "Continuous over-current");  // sub-class
  EXPECT_STREQ(error_code_name(0x3215), "DC link over-voltage");
  EXPECT_STREQ(error_code_name(0x4999), "Temperature");  // group
  EXPECT_STREQ(error_code_name(0x8130), "Life guard error or heartbeat error");
  EXPECT_STREQ(error_code_name(0x0000), "Error reset or no error");
}

TEST(Emcy, other_frames_and_malformed_emcy_are_not_emergencies) {
  EXPECT_FALSE(decode_emcy(parse_frame("080#")));        // SYNC
  EXPECT_FALSE(decode_emcy(parse_frame("082#118621")));  // DLC 3
  EXPECT_TRUE(is_emcy_id(parse_frame("082#118621")));
  EXPECT_FALSE(decode_emcy(parse_frame("100#1186210102030405")));
}

}  // namespace
}  // namespace joule::canopen
