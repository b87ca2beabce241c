// SPDX-License-Identifier: Apache-2.0
// The slave's PDOs: remapped by the master's configure_pdo over a real SDO server, then SYNC
// gives the mapped data byte for byte; refused mappings carry their abort codes.
#include "joule/canopen/slave/pdo_slave.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/pdo.hpp"
#include "joule/canopen/slave/sdo_server.hpp"

namespace joule::canopen::slave {
namespace {

using namespace std::chrono_literals;
using Bytes = std::vector<std::uint8_t>;

class PdoSlaveTest : public ::testing::Test {
 protected:
  LoopbackNetwork net;
  std::unique_ptr<LoopbackBus> master = net.connect("master");
  std::unique_ptr<LoopbackBus> node = net.connect("node");
  Dictionary od = [] {
    Dictionary d;
    d.add(0x1000, 0, "Device type", DataType::kUnsigned32, Access::kReadOnly, 0x00020192);
    d.add(0x6040, 0, "Controlword", DataType::kUnsigned16, Access::kReadWriteWrite, 0, true);
    d.add(0x6041, 0, "Statusword", DataType::kUnsigned16, Access::kReadOnly, 0x0637, true);
    d.add(0x6064, 0, "Position actual value", DataType::kInteger32, Access::kReadOnly, 1000, true);
    d.add(0x607A, 0, "Target position", DataType::kInteger32, Access::kReadWriteWrite, 0, true);
    return d;
  }();
  PdoSlave pdo{*node, 2, od};
  SdoServer server{*node, 2, od};
  PdoSlave::TimePoint t{};

  // Runs the node on its own thread while `f` (a blocking master call) runs.
  template <typename F>
  void with_node_running(F&& f) {
    std::atomic<bool> stop{false};
    std::thread th([&] {
      ReceivedFrame r;
      std::error_code ec;
      while (!stop) {
        if (node->wait(2ms, ec) && node->receive(r, ec)) {
          if (!server.on_frame(r.frame, t)) pdo.on_frame(r.frame, t, true);
        }
      }
    });
    f();
    stop = true;
    th.join();
  }
  void deliver() {  // single-threaded: every frame the master sent reaches the node
    ReceivedFrame r;
    std::error_code ec;
    while (node->receive(r, ec)) {
      if (!server.on_frame(r.frame, t)) pdo.on_frame(r.frame, t, true);
    }
  }
  std::vector<std::string> at_master() {
    std::vector<std::string> out;
    ReceivedFrame r;
    std::error_code ec;
    while (master->receive(r, ec)) out.push_back(format_frame(r.frame));
    return out;
  }
};

TEST_F(PdoSlaveTest, a_remap_over_sdo_then_sync_gives_the_mapped_data) {
  PdoConfig tpdo;
  tpdo.direction = PdoDirection::kTransmit;
  tpdo.transmission_type = 1;
  tpdo.mapping = PdoMapping::of({{0x6041, 0, 16}, {0x6064, 0, 32}});
  PdoConfig rpdo;
  rpdo.transmission_type = 1;
  rpdo.mapping = PdoMapping::of({{0x6040, 0, 16}, {0x607A, 0, 32}});
  with_node_running([&] {
    configure_pdo(*master, 2, tpdo);
    configure_pdo(*master, 2, rpdo);
  });
  at_master();
  master->send(parse_frame("202#0F00D0070000"));
  deliver();
  EXPECT_EQ(od.get_int(0x607A, 0), 0);  // synchronous: not before the SYNC
  master->send(parse_frame("080#"));
  deliver();
  EXPECT_EQ(od.get_int(0x6040, 0), 0x0F);
  EXPECT_EQ(od.get_int(0x607A, 0), 2000);
  EXPECT_EQ(at_master(), (std::vector<std::string>{"182#3706E8030000"}));
}

TEST_F(PdoSlaveTest, mappings_that_cannot_be_are_refused_with_their_codes) {
  auto write = [&](std::uint16_t i, std::uint8_t s, std::uint32_t v, std::size_t n) {
    Bytes b(n);
    for (std::size_t k = 0; k < n; ++k) b[k] = static_cast<std::uint8_t>(v >> (8 * k));
    return od.write(i, s, b);
  };
  ASSERT_FALSE(write(0x1A00, 1, 0x10000020, 4));  // 0x1000 is not mappable
  EXPECT_EQ(write(0x1A00, 0, 1, 1), SdoAbort::kObjectNotMappable);
  ASSERT_FALSE(write(0x1A00, 1, 0x60410020, 4));  // 32 bits of a 16-bit object
  EXPECT_EQ(write(0x1A00, 0, 1, 1), SdoAbort::kLengthMismatch);
  ASSERT_FALSE(write(0x1A00, 1, 0x60400010, 4));  // entries alone are not checked
  ASSERT_FALSE(write(0x1A00, 1, 0x60640020, 4));
  ASSERT_FALSE(write(0x1A00, 2, 0x60640020, 4));
  ASSERT_FALSE(write(0x1A00, 3, 0x60410010, 4));
  EXPECT_EQ(write(0x1A00, 0, 3, 1), SdoAbort::kPdoLengthExceeded);  // 80 bits
  EXPECT_EQ(write(0x1600, 0, 9, 1), SdoAbort::kValueTooHigh);
  ASSERT_FALSE(write(0x1600, 1, 0x60410010, 4));
  EXPECT_EQ(write(0x1600, 0, 1, 1), SdoAbort::kObjectNotMappable);  // read-only into an RPDO
  ASSERT_FALSE(write(0x1A00, 0, 2, 1));
  EXPECT_EQ(write(0x1A00, 1, 0x60410010, 4), SdoAbort::kDataNotTransferredDeviceState);  // sub 0 first
  EXPECT_EQ(write(0x1800, 2, 241, 1), SdoAbort::kInvalidValue);
  EXPECT_EQ(write(0x1800, 1, 0x00000800, 4), SdoAbort::kInvalidValue);
}

TEST_F(PdoSlaveTest, short_rpdos_are_an_emcy_and_ignored_rpdos_are_counted) {
  std::vector<std::uint16_t> errors;
  pdo.on_error = [&](std::uint16_t c) { errors.push_back(c); };
  od.write(0x1600, 1, Bytes{0x10, 0x00, 0x40, 0x60});
  od.write(0x1600, 2, Bytes{0x20, 0x00, 0x7A, 0x60});
  od.write(0x1600, 0, Bytes{2});
  pdo.on_frame(parse_frame("202#0F00"), t, true);
  EXPECT_EQ(errors, (std::vector<std::uint16_t>{0x8210}));
  pdo.ignore_rpdos_for(2);
  pdo.on_frame(parse_frame("202#0F00E8030000"), t, true);  // event-driven (254): would apply at once
  EXPECT_EQ(od.get_int(0x607A, 0), 0);
  pdo.on_frame(parse_frame("080#"), t, true);
  pdo.on_frame(parse_frame("080#"), t, true);
  pdo.on_frame(parse_frame("202#0F00E8030000"), t, true);
  EXPECT_EQ(od.get_int(0x607A, 0), 1000);
  EXPECT_EQ(pdo.stats().rpdos_ignored, 1U);
  pdo.on_frame(parse_frame("202#0000D0070000"), t, false);  // not operational: no effect
  EXPECT_EQ(od.get_int(0x607A, 0), 1000);
}

TEST_F(PdoSlaveTest, event_driven_tpdos_follow_their_timer) {
  od.write(0x1A00, 1, Bytes{0x10, 0x00, 0x41, 0x60});
  od.write(0x1A00, 0, Bytes{1});
  od.write(0x1800, 5, Bytes{50, 0});  // every 50 ms
  pdo.poll(t, true);
  pdo.poll(t + 49ms, true);
  pdo.poll(t + 50ms, true);
  pdo.trigger(1, true);
  EXPECT_EQ(at_master(), (std::vector<std::string>{"182#3706", "182#3706", "182#3706"}));
}

}  // namespace
}  // namespace joule::canopen::slave
