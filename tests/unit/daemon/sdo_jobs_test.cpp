// SPDX-License-Identifier: Apache-2.0
// Clients' SDO jobs against a scripted node on the loopback bus: one transfer at a time per
// node, each answered (value, abort), a busy node left alone, a departed client's waiting jobs
// dropped, and the queue bounded.
#include "joule/daemon/sdo_jobs.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <thread>

#include "joule/canopen/loopback_bus.hpp"
#include "scripted_sdo_node.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using Json = nlohmann::json;

struct Answer {
  ClientId client;
  Json id;
  Json body;
};

class SdoJobs : public ::testing::Test {
 protected:
  canopen::LoopbackNetwork net;
  std::unique_ptr<canopen::LoopbackBus> bus = net.connect("worker");
  canopen::Master master{*bus};
  joule::testing::ScriptedSdoNode node{net, 2, {{{0x6041, 0}, {0x37, 0x06}}, {{0x6060, 0}, {0x08}}}};
  SdoJobQueue queue;
  std::vector<Answer> answers;
  bool node_busy = false;

  void SetUp() override { master.add_node(2, canopen::SdoConfig{}); }
  void run_until(std::size_t count) {
    for (int i = 0; i < 400 && answers.size() < count; ++i) {
      master.process(std::chrono::steady_clock::now());
      queue.run(
          master, [&](canopen::NodeId) { return node_busy; }, std::chrono::steady_clock::now(),
          [&](ClientId c, const Json& id, const Json& body) {
            answers.push_back({c, id, body});
          });
      std::this_thread::sleep_for(2ms);
    }
  }
  static protocol::SdoRequest read(std::uint16_t index, canopen::DataType type) {
    protocol::SdoRequest r;
    r.node = 2;
    r.index = index;
    r.type = type;
    return r;
  }
};

TEST_F(SdoJobs, each_job_is_answered_in_order_with_its_value_or_its_abort) {
  queue.push(1, 10, read(0x6041, canopen::DataType::kUnsigned16));
  queue.push(1, 11, read(0x7777, canopen::DataType::kUnsigned16));  // the node has no such object
  protocol::SdoRequest write = read(0x6060, canopen::DataType::kInteger8);
  write.upload = false;
  write.data = {9};
  queue.push(2, 12, write);
  EXPECT_EQ(queue.pending(), 3U);
  run_until(3);
  ASSERT_EQ(answers.size(), 3U);
  EXPECT_EQ(answers[0].id, 10);
  EXPECT_EQ(answers[0].body["hex"], "3706");
  EXPECT_EQ(answers[1].id, 11);
  EXPECT_EQ(answers[1].body["abort_code"], "0x06020000");
  EXPECT_TRUE(answers[1].body["by_server"].get<bool>());
  EXPECT_EQ(answers[2].client, 2U);
  EXPECT_TRUE(answers[2].body.value("ok", false));
  EXPECT_EQ(node.object(0x6060, 0), std::vector<std::uint8_t>({9}));
  EXPECT_EQ(queue.pending(), 0U);
  // One at a time: the second request went out after the first answer.
  const auto requests = node.requests();
  ASSERT_EQ(requests.size(), 3U);
  EXPECT_THAT(requests[0], HasSubstr("602#4041600000000000"));
}

TEST_F(SdoJobs, a_busy_node_waits_and_a_departed_clients_waiting_jobs_are_dropped) {
  node_busy = true;
  queue.push(1, 1, read(0x6041, canopen::DataType::kUnsigned16));
  queue.push(2, 2, read(0x6041, canopen::DataType::kUnsigned16));
  run_until(1);
  EXPECT_TRUE(answers.empty()) << "nothing goes to a node that jouled reconfigures";
  EXPECT_TRUE(node.requests().empty());
  queue.drop_client(1);
  node_busy = false;
  run_until(1);
  ASSERT_EQ(answers.size(), 1U);
  EXPECT_EQ(answers[0].client, 2U);
}

TEST_F(SdoJobs, a_node_that_is_not_an_axis_is_answered_and_the_queue_is_bounded) {
  protocol::SdoRequest r = read(0x1000, canopen::DataType::kUnsigned32);
  r.node = 9;
  queue.push(1, 5, r);
  run_until(1);
  ASSERT_EQ(answers.size(), 1U);
  EXPECT_THAT(answers[0].body.value("error", ""), HasSubstr("node 9 is not an axis"));
  for (std::size_t i = 0; i < SdoJobQueue::kMaxPerNode; ++i)
    queue.push(1, i, read(0x6041, canopen::DataType::kUnsigned16));
  EXPECT_THROW(queue.push(1, 99, read(0x6041, canopen::DataType::kUnsigned16)), std::runtime_error);
}

}  // namespace
}  // namespace joule::daemon
