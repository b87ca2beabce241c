// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/master.hpp"

#include <gtest/gtest.h>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;

struct Listener final : MasterListener {
  std::vector<std::string> events;
  void OnEmcy(const Emergency& e) noexcept override { events.push_back(describe(e)); }
  void OnBusError(const BusError& e) noexcept override { events.push_back("bus: " + describe(e)); }
  void OnFrame(const ReceivedFrame& r) noexcept override { events.push_back("frame " + format_frame(r.frame)); }
  void OnState(NodeId n, NmtState s) noexcept override {
    events.push_back("state " + std::to_string(n) + " " + std::string(to_string(s)));
  }
};

TEST(Master, every_frame_goes_to_its_owner_and_strays_are_counted) {
  LoopbackNetwork net;
  auto bus = net.connect("master");
  auto wire = net.connect("wire");
  Listener l;
  Master m(*bus, &l);
  m.add_node(2, SdoConfig{}, 100ms);
  const auto t = Master::TimePoint{};
  ASSERT_FALSE(m.sdo(2)->start_upload(0x1000, 0, t));
  for (const char* f : {"702#7F", "082#1186210000000000", "082#11", "182#37060000", "583#4300100092010200",
                        "582#4300100092010200", "20000040#0000000000000000"}) {
    wire->send(parse_frame(f));
  }
  m.process(t);
  EXPECT_FALSE(m.sdo(2)->busy());
  EXPECT_EQ(m.sdo(2)->data(), (std::vector<std::uint8_t>{0x92, 0x01, 0x02, 0x00}));
  EXPECT_EQ(m.stats().sdo_unexpected_node, 1U);  // node 3 has no client
  EXPECT_EQ(m.stats().emcy_malformed, 1U);
  EXPECT_EQ(m.stats().frames, 7U);
  EXPECT_EQ(l.events, (std::vector<std::string>{
                          "state 2 pre-operational",
                          "node 2: EMCY 0x8611 Following error, error register 0x21, manufacturer 00 00 00 00 00",
                          "frame 182#37060000", "bus: bus-off"}));
  EXPECT_FALSE(m.nmt().heartbeat_lost(2));
  m.process(t + 150ms);
  EXPECT_TRUE(m.nmt().heartbeat_lost(2));
  EXPECT_THROW(m.add_node(0), std::invalid_argument);
}

}  // namespace
}  // namespace joule::canopen
