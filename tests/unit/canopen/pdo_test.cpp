// SPDX-License-Identifier: Apache-2.0
// PDO mapping, encoding, and the remote configuration sequence byte for byte.
#include "joule/canopen/pdo.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;

const PdoMapping kCspRpdo = PdoMapping::of({{0x6040, 0, 16}, {0x607A, 0, 32}});

TEST(Pdo, mapping_entries_are_index_sub_and_bit_length) {
  EXPECT_EQ(mapping_entry({0x6040, 0, 16}), 0x60400010U);
  EXPECT_EQ(parse_mapping_entry(0x607A0020), (MappedObject{0x607A, 0, 32}));
  EXPECT_EQ(kCspRpdo.bytes(), 6U);
  EXPECT_THROW(PdoMapping::of({{0x6040, 0, 12}}), std::invalid_argument);
  EXPECT_THROW(PdoMapping::of({{0x1, 0, 32}, {0x2, 0, 32}, {0x3, 0, 8}}), std::invalid_argument);
}

TEST(Pdo, values_are_packed_little_endian_in_mapping_order) {
  Frame f;
  const std::array<std::uint64_t, 2> values{0x000F, static_cast<std::uint32_t>(-1000)};
  ASSERT_FALSE(encode_pdo(kCspRpdo, values, cob::rpdo(1, 2), f));
  EXPECT_EQ(format_frame(f), "202#0F0018FCFFFF");
  std::array<std::uint64_t, 2> back{};
  ASSERT_FALSE(decode_pdo(kCspRpdo, f, back));
  EXPECT_EQ(back, values);
  EXPECT_EQ(decode_pdo(kCspRpdo, parse_frame("202#0F0018"), back), std::errc::message_size);
}

TEST(Pdo, remote_configuration_follows_the_standards_order) {
  PdoConfig c;
  c.direction = PdoDirection::kTransmit;
  c.number = 1;
  c.transmission_type = 1;
  c.mapping = PdoMapping::of({{0x6041, 0, 16}, {0x6064, 0, 32}, {0x6078, 0, 16}});
  const std::vector<SdoWrite> expected{
      {0x1800, 1, 0x80000182, 4},                                                 // invalidate
      {0x1800, 2, 1, 1},                                                          // every SYNC
      {0x1800, 3, 0, 2},          {0x1800, 5, 0, 2},          {0x1A00, 0, 0, 1},  // no entries while they change
      {0x1A00, 1, 0x60410010, 4}, {0x1A00, 2, 0x60640020, 4}, {0x1A00, 3, 0x60780010, 4},
      {0x1A00, 0, 3, 1},          {0x1800, 1, 0x00000182, 4},  // valid again
  };
  EXPECT_EQ(pdo_configuration(c, 2), expected);
  c.transmission_type = 241;
  EXPECT_THROW(pdo_configuration(c, 2), std::invalid_argument);
  c.transmission_type = 254;
  c.number = 5;
  EXPECT_THROW(pdo_configuration(c, 2), std::invalid_argument);  // no predefined COB-ID
}

// A node that answers every SDO download, or aborts the write to one object.
class ScriptedNode {
 public:
  ScriptedNode(LoopbackNetwork& net, std::uint32_t abort_entry = 0)
      : bus_(net.connect("node")), abort_entry_(abort_entry) {
    thread_ = std::thread([this] { run(); });
  }
  ~ScriptedNode() {
    stop_ = true;
    thread_.join();
  }
  std::vector<std::string> requests;

 private:
  void run() {
    ReceivedFrame r;
    std::error_code ec;
    while (!stop_) {
      if (!bus_->wait(5ms, ec) || !bus_->receive(r, ec)) continue;
      if (r.frame.id() != 0x602) continue;
      requests.push_back(format_frame(r.frame));
      const auto& f = r.frame;
      const std::uint32_t value =
          std::uint32_t{f[4]} | std::uint32_t{f[5]} << 8 | std::uint32_t{f[6]} << 16 | std::uint32_t{f[7]} << 24;
      std::array<std::uint8_t, 8> reply{0x60, f[1], f[2], f[3], 0, 0, 0, 0};
      if (abort_entry_ != 0 && value == abort_entry_) reply = {0x80, f[1], f[2], f[3], 0x41, 0x00, 0x04, 0x06};
      bus_->send(Frame::data(0x582, reply));
    }
  }
  std::unique_ptr<LoopbackBus> bus_;
  std::uint32_t abort_entry_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

TEST(Pdo, remote_configuration_is_sent_as_expedited_sdo_writes) {
  LoopbackNetwork net;
  auto master = net.connect("master");
  std::vector<std::string> got;
  {
    ScriptedNode node(net);
    PdoConfig c;
    c.direction = PdoDirection::kReceive;
    c.mapping = kCspRpdo;
    configure_pdo(*master, 2, c);
    std::this_thread::sleep_for(10ms);
    got = node.requests;
  }
  EXPECT_EQ(got, (std::vector<std::string>{"602#2300140102020080", "602#2F00140201000000", "602#2F00160000000000",
                                           "602#2300160110004060", "602#2300160220007A60", "602#2F00160002000000",
                                           "602#2300140102020000"}));
}

TEST(Pdo, a_refused_mapping_names_the_write_and_the_abort) {
  LoopbackNetwork net;
  auto master = net.connect("master");
  ScriptedNode node(net, 0x607A0020);
  PdoConfig c;
  c.mapping = kCspRpdo;
  try {
    configure_pdo(*master, 2, c);
    FAIL();
  } catch (const std::system_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("RPDO1 of node 2: writing 0x1600:02 = 0x607A0020"));
    EXPECT_THAT(e.what(), HasSubstr("Object cannot be mapped to the PDO"));
    EXPECT_EQ(e.code(), SdoAbort::kObjectNotMappable);
  }
}

}  // namespace
}  // namespace joule::canopen
