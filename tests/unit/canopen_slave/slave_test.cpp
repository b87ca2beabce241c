// SPDX-License-Identifier: Apache-2.0
// The slave side that joule-vdrive builds on: the object dictionary's SDO checks and the NMT
// slave, byte for byte with an injected clock.
#include <gtest/gtest.h>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/slave/dictionary.hpp"
#include "joule/canopen/slave/nmt_slave.hpp"

namespace joule::canopen::slave {
namespace {

using namespace std::chrono_literals;
using Bytes = std::vector<std::uint8_t>;

Dictionary make_dictionary() {
  Dictionary d;
  d.add(0x1000, 0, "Device type", DataType::kUnsigned32, Access::kReadOnly, 0x00020192);
  d.add(0x1017, 0, "Producer heartbeat time", DataType::kUnsigned16, Access::kReadWrite, 0);
  auto& mode = d.add(0x6060, 0, "Modes of operation", DataType::kInteger8, Access::kReadWrite, 8);
  mode.min = 1;
  mode.max = 10;
  d.add(0x6040, 0, "Controlword", DataType::kUnsigned16, Access::kReadWriteWrite, 0, true);
  d.add(0x1018, 0, "Highest sub-index", DataType::kUnsigned8, Access::kReadOnly, 4);
  d.add(0x1018, 1, "Vendor-ID", DataType::kUnsigned32, Access::kReadOnly, 0x12345678);
  d.add(0x2100, 0, "Write-only", DataType::kUnsigned8, Access::kWriteOnly, 0);
  return d;
}

TEST(Dictionary, sdo_access_is_checked_with_the_standards_codes) {
  Dictionary d = make_dictionary();
  Bytes out;
  ASSERT_FALSE(d.read(0x1000, 0, out));
  EXPECT_EQ(out, (Bytes{0x92, 0x01, 0x02, 0x00}));
  EXPECT_EQ(d.read(0x1234, 0, out), SdoAbort::kObjectDoesNotExist);
  EXPECT_EQ(d.read(0x1018, 9, out), SdoAbort::kSubIndexDoesNotExist);
  EXPECT_EQ(d.read(0x2100, 0, out), SdoAbort::kReadOfWriteOnly);
  EXPECT_EQ(d.write(0x1000, 0, Bytes{1, 2, 3, 4}), SdoAbort::kWriteOfReadOnly);
  EXPECT_EQ(d.write(0x1017, 0, Bytes{1, 2, 3}), SdoAbort::kLengthTooHigh);
  EXPECT_EQ(d.write(0x1017, 0, Bytes{1}), SdoAbort::kLengthTooLow);
  EXPECT_EQ(d.write(0x6060, 0, Bytes{11}), SdoAbort::kValueTooHigh);
  EXPECT_EQ(d.write(0x6060, 0, Bytes{0}), SdoAbort::kValueTooLow);
  EXPECT_EQ(d.write(0x6060, 0, Bytes{0xFF}), SdoAbort::kValueTooLow);  // -1 for an INTEGER8
  ASSERT_FALSE(d.write(0x6060, 0, Bytes{9}));
  EXPECT_EQ(d.get_int(0x6060, 0), 9);
  EXPECT_THROW(d.add(0x6060, 0, "again", DataType::kInteger8, Access::kReadWrite, 0), std::invalid_argument);
}

TEST(Dictionary, hooks_see_writes_and_can_refuse_them) {
  Dictionary d = make_dictionary();
  int seen = 0;
  d.find(0x6040, 0)->on_write = [&](const ObjectEntry& e) -> std::error_code {
    seen = static_cast<int>(e.value[0] | e.value[1] << 8);
    return seen == 0xFFFF ? std::error_code(SdoAbort::kDataNotTransferredDeviceState) : std::error_code();
  };
  ASSERT_FALSE(d.write(0x6040, 0, Bytes{0x0F, 0x00}));
  EXPECT_EQ(seen, 0x0F);
  EXPECT_EQ(d.write(0x6040, 0, Bytes{0xFF, 0xFF}), SdoAbort::kDataNotTransferredDeviceState);
  EXPECT_EQ(d.get_int(0x6040, 0), 0x0F);  // the old value is back
  d.find(0x1000, 0)->on_read = [](ObjectEntry& e) { e.value = {1, 0, 0, 0}; };
  Bytes out;
  d.read(0x1000, 0, out);
  EXPECT_EQ(out, (Bytes{1, 0, 0, 0}));
}

class NmtSlaveTest : public ::testing::Test {
 protected:
  LoopbackNetwork net;
  std::unique_ptr<LoopbackBus> node_bus = net.connect("node");
  std::unique_ptr<LoopbackBus> wire = net.connect("wire");
  Dictionary od = make_dictionary();
  NmtSlave nmt{*node_bus, 2, od};
  NmtSlave::TimePoint t{};

  std::vector<std::string> sent() {
    std::vector<std::string> out;
    ReceivedFrame r;
    std::error_code ec;
    while (wire->receive(r, ec)) out.push_back(format_frame(r.frame));
    return out;
  }
};

TEST_F(NmtSlaveTest, boots_into_pre_operational_and_follows_nmt_commands) {
  nmt.boot(t);
  EXPECT_EQ(sent(), (std::vector<std::string>{"702#00"}));
  EXPECT_EQ(nmt.state(), NmtState::kPreOperational);
  nmt.on_frame(parse_frame("000#0102"), t);
  EXPECT_EQ(nmt.state(), NmtState::kOperational);
  nmt.on_frame(parse_frame("000#0203"), t);  // another node
  EXPECT_EQ(nmt.state(), NmtState::kOperational);
  nmt.on_frame(parse_frame("000#0200"), t);  // all nodes
  EXPECT_EQ(nmt.state(), NmtState::kStopped);
  nmt.on_frame(parse_frame("000#8002"), t);
  EXPECT_EQ(nmt.state(), NmtState::kPreOperational);
  nmt.on_frame(parse_frame("000#01"), t);
  nmt.on_frame(parse_frame("000#0702"), t);
  EXPECT_EQ(nmt.stats().bad_frames, 2U);
}

TEST_F(NmtSlaveTest, heartbeats_follow_0x1017_with_the_state) {
  nmt.boot(t);
  sent();
  nmt.poll(t + 1s);
  EXPECT_TRUE(sent().empty());  // 0x1017 = 0: no heartbeat
  ASSERT_FALSE(od.write(0x1017, 0, Bytes{100, 0}));
  nmt.poll(t + 1s);
  nmt.poll(t + 1050ms);
  nmt.on_frame(parse_frame("000#0102"), t + 1060ms);
  nmt.poll(t + 1100ms);
  EXPECT_EQ(sent(), (std::vector<std::string>{"702#7F", "702#05"}));
  nmt.set_heartbeat_enabled(false);
  nmt.poll(t + 1200ms);
  EXPECT_TRUE(sent().empty());
}

TEST_F(NmtSlaveTest, node_guarding_answers_with_a_toggling_bit) {
  nmt.boot(t);
  sent();
  nmt.on_frame(parse_frame("702#R1"), t);
  nmt.on_frame(parse_frame("702#R1"), t);
  EXPECT_EQ(sent(), (std::vector<std::string>{"702#7F", "702#FF"}));
}

TEST_F(NmtSlaveTest, reset_communication_restores_0x1000_to_0x1FFF_and_boots_again) {
  std::vector<NmtCommand> resets;
  nmt.on_reset = [&](NmtCommand c) { resets.push_back(c); };
  nmt.boot(t);
  ASSERT_FALSE(od.write(0x1017, 0, Bytes{100, 0}));
  ASSERT_FALSE(od.write(0x6060, 0, Bytes{9}));
  nmt.on_frame(parse_frame("000#0102"), t);
  sent();
  nmt.on_frame(parse_frame("000#8202"), t);
  EXPECT_EQ(od.get_int(0x1017, 0), 0);
  EXPECT_EQ(od.get_int(0x6060, 0), 9);  // the application's objects keep their values
  EXPECT_EQ(nmt.state(), NmtState::kPreOperational);
  EXPECT_EQ(sent(), (std::vector<std::string>{"702#00"}));
  nmt.on_frame(parse_frame("000#8100"), t);  // reset node: everything
  EXPECT_EQ(od.get_int(0x6060, 0), 8);
  EXPECT_EQ(resets, (std::vector<NmtCommand>{NmtCommand::kResetCommunication, NmtCommand::kResetNode}));
}

TEST_F(NmtSlaveTest, a_silent_node_sends_nothing) {
  nmt.set_silent(true);
  nmt.boot(t);
  nmt.on_frame(parse_frame("702#R1"), t);
  EXPECT_TRUE(sent().empty());
}

}  // namespace
}  // namespace joule::canopen::slave

#include "joule/canopen/slave/emcy_producer.hpp"

namespace joule::canopen::slave {
namespace {

TEST(EmcyProducer, sends_records_and_clears_errors_within_the_inhibit_time) {
  LoopbackNetwork net;
  auto node = net.connect();
  auto wire = net.connect();
  Dictionary od;
  EmcyProducer emcy(*node, 2, od);
  const auto t = EmcyProducer::TimePoint{};
  auto sent = [&] {
    std::vector<std::string> out;
    ReceivedFrame r;
    std::error_code ec;
    while (wire->receive(r, ec)) out.push_back(format_frame(r.frame));
    return out;
  };
  od.write(0x1015, 0, Bytes{100, 0});  // 10 ms
  emcy.raise(0x8611, error_register::kDeviceProfile, t, {1, 2, 3, 4, 5});
  emcy.raise(0x2310, error_register::kCurrent, t + 5ms);  // inhibited
  EXPECT_EQ(sent(), (std::vector<std::string>{"082#1186210102030405"}));
  emcy.poll(t + 9ms);
  EXPECT_TRUE(sent().empty());
  emcy.poll(t + 10ms);
  EXPECT_EQ(sent(), (std::vector<std::string>{"082#1023230000000000"}));
  EXPECT_EQ(od.get_int(0x1001, 0), 0x23);
  EXPECT_EQ(od.get_int(0x1003, 0), 2);
  EXPECT_EQ(od.get_int(0x1003, 1), 0x2310);  // newest first
  EXPECT_EQ(od.get_int(0x1003, 2), 0x8611);
  EXPECT_EQ(od.write(0x1003, 0, Bytes{1}), SdoAbort::kInvalidValue);
  ASSERT_FALSE(od.write(0x1003, 0, Bytes{0}));
  EXPECT_EQ(od.get_int(0x1003, 1), 0);
  emcy.clear(t + 50ms);
  EXPECT_EQ(sent(), (std::vector<std::string>{"082#0000000000000000"}));
  EXPECT_EQ(od.get_int(0x1001, 0), 0);
}

}  // namespace
}  // namespace joule::canopen::slave
