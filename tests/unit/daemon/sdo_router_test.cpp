// SPDX-License-Identifier: Apache-2.0
// The SDO routing on two loopback buses with a scripted node on each: a brake write and a homing
// write reach their axis's node on its own bus and end at their own component; a control client's
// read ends at the client; a refused write comes back failed with the drive's reason; a busy node
// waits, a departed client's jobs are dropped and a full queue says so.
#include "joule/daemon/sdo_router.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <thread>
#include <vector>

#include "joule/canopen/loopback_bus.hpp"
#include "scripted_sdo_node.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using Json = nlohmann::json;

config::Config two_buses() {
  config::Config c;
  c.buses.resize(2);
  c.axes.resize(2);
  c.axes[0].name = "lift";
  c.axes[0].node = 2;
  c.axes[0].bus = 0;
  c.axes[1].name = "wheel";
  c.axes[1].node = 3;
  c.axes[1].bus = 1;
  return c;
}

struct Answer {
  ClientId client;
  Json id;
  Json body;
};

class SdoRouting : public ::testing::Test {
 protected:
  config::Config config = two_buses();
  canopen::LoopbackNetwork net0, net1;
  std::unique_ptr<canopen::LoopbackBus> bus0 = net0.connect("worker 0"), bus1 = net1.connect("worker 1");
  canopen::Master master0{*bus0}, master1{*bus1};
  joule::testing::ScriptedSdoNode lift{net0, 2, {{{0x60FE, 1}, {0, 0, 0, 0}}, {{0x6041, 0}, {0x37, 0x06}}}};
  joule::testing::ScriptedSdoNode wheel{net1, 3, {{{0x6060, 0}, {0x08}}, {{0x60FE, 1}, {0, 0, 0, 0}}}};
  SdoRouter router{config, [this](std::size_t bus) -> canopen::Master& { return bus == 0 ? master0 : master1; }};
  std::vector<SdoCompletion> braked, homed;
  std::vector<Answer> answers;
  bool busy = false;

  void SetUp() override {
    master0.add_node(2, canopen::SdoConfig{});
    master1.add_node(3, canopen::SdoConfig{});
    router.brakes().deliver_to([this](const SdoCompletion& c) { braked.push_back(c); });
    router.homing().deliver_to([this](const SdoCompletion& c) { homed.push_back(c); });
  }
  void run_until(std::size_t ended) {
    for (int i = 0; i < 400 && braked.size() + homed.size() + answers.size() < ended; ++i) {
      const auto now = std::chrono::steady_clock::now();
      master0.process(now);
      master1.process(now);
      router.run(
          now, [this](std::size_t, canopen::NodeId) { return busy; },
          [this](ClientId c, const Json& id, const Json& body) {
            answers.push_back({c, id, body});
          });
      std::this_thread::sleep_for(2ms);
    }
  }
};

TEST_F(SdoRouting, each_write_reaches_its_axis_on_its_bus_and_ends_where_it_was_queued) {
  ASSERT_TRUE(router.brakes().write(
      {.axis = 0, .index = 0x60FE, .sub = 1, .type = canopen::DataType::kUnsigned32, .value = 1, .tag = 7}));
  ASSERT_TRUE(router.homing().write(
      {.axis = 1, .index = 0x6060, .sub = 0, .type = canopen::DataType::kInteger8, .value = 6, .tag = 3}));
  protocol::SdoRequest read;
  read.node = 2;
  read.index = 0x6041;
  read.type = canopen::DataType::kUnsigned16;
  router.queue(0, 5, 42, read);
  EXPECT_EQ(router.pending(), 3U);
  run_until(3);
  ASSERT_EQ(braked.size(), 1U);
  EXPECT_TRUE(braked[0].ok) << braked[0].error;
  EXPECT_EQ(braked[0].write.tag, 7U);
  EXPECT_EQ(lift.object(0x60FE, 1), std::vector<std::uint8_t>({1, 0, 0, 0}));
  ASSERT_EQ(homed.size(), 1U);
  EXPECT_TRUE(homed[0].ok) << homed[0].error;
  EXPECT_EQ(homed[0].write.axis, 1U);
  EXPECT_EQ(wheel.object(0x6060, 0), std::vector<std::uint8_t>({6})) << "on the wheel's own bus";
  EXPECT_TRUE(wheel.requests().size() == 1U) << "the lift's jobs never went to bus 1";
  ASSERT_EQ(answers.size(), 1U);
  EXPECT_EQ(answers[0].client, 5U);
  EXPECT_EQ(answers[0].id, 42);
  EXPECT_EQ(answers[0].body["hex"], "3706");
  EXPECT_EQ(router.pending(), 0U);
}

TEST_F(SdoRouting, a_refused_write_ends_failed_with_the_drives_reason) {
  wheel.make_read_only(0x6060, 0);
  ASSERT_TRUE(router.homing().write(
      {.axis = 1, .index = 0x6060, .sub = 0, .type = canopen::DataType::kInteger8, .value = 6, .tag = 1}));
  run_until(1);
  ASSERT_EQ(homed.size(), 1U);
  EXPECT_FALSE(homed[0].ok);
  EXPECT_THAT(homed[0].error, HasSubstr("0x06010002"));
  EXPECT_EQ(wheel.object(0x6060, 0), std::vector<std::uint8_t>({8}));
  EXPECT_TRUE(braked.empty());
  EXPECT_TRUE(answers.empty());
}

TEST_F(SdoRouting, a_busy_node_waits_a_departed_clients_jobs_are_dropped_and_a_full_queue_says_so) {
  protocol::SdoRequest read;
  read.node = 3;
  read.index = 0x6060;
  read.type = canopen::DataType::kInteger8;
  busy = true;
  router.queue(1, 8, 1, read);
  router.queue(1, 9, 2, read);
  run_until(1);
  EXPECT_TRUE(answers.empty());
  EXPECT_TRUE(wheel.requests().empty()) << "nothing goes to a node that jouled reconfigures";
  router.drop_client(8);
  busy = false;
  run_until(1);
  ASSERT_EQ(answers.size(), 1U);
  EXPECT_EQ(answers[0].client, 9U);
  for (std::size_t i = 0; i < SdoJobQueue::kMaxPerNode; ++i) router.queue(1, 9, i, read);
  EXPECT_THROW(router.queue(1, 9, 99, read), std::runtime_error);
  EXPECT_FALSE(router.brakes().write(
      {.axis = 1, .index = 0x60FE, .sub = 1, .type = canopen::DataType::kUnsigned32, .value = 1, .tag = 0}))
      << "a component's write into a full queue is refused, not lost";
  EXPECT_THROW(router.queue(2, 9, 1, read), std::out_of_range) << "no such bus";
}

}  // namespace
}  // namespace joule::daemon
