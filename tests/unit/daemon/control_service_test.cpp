// SPDX-License-Identifier: Apache-2.0
// The control requests carried out, on their own: lines in, answers and commands out, against a
// fake cycle, buses, SDO writer and log and the real components. Garbage, a blank line, a full
// command queue, a stopping jouled, an SDO to a node that is not an axis, waiting and watching
// clients, and a client that goes away.
#include "joule/daemon/control_service.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using testing::FakeCycle;
using testing::FakeLog;
using testing::FakeSdo;
using ::testing::HasSubstr;
using Json = nlohmann::json;

class FakeBuses final : public BusPort {
 public:
  std::error_code send_nmt(std::size_t bus, canopen::NmtCommand, unsigned node) override {
    nmt.emplace_back(bus, node);
    return {};
  }
  bool has_node(std::size_t, canopen::NodeId node) const override { return node == 2 || node == 3; }
  void queue_sdo(std::size_t bus, ClientId client, const Json&, const protocol::SdoRequest& r) override {
    if (full) throw std::runtime_error("node 2 has 64 SDO requests waiting already");
    sdo.push_back({bus, client, r.index});
  }
  void drop_client(ClientId client) override { dropped.push_back(client); }
  struct Sdo {
    std::size_t bus;
    ClientId client;
    std::uint16_t index;
  };
  std::vector<std::pair<std::size_t, unsigned>> nmt;
  std::vector<Sdo> sdo;
  std::vector<ClientId> dropped;
  bool full = false;
};

config::Config two_axes(const std::string& dir) {
  config::Config c;
  c.buses.resize(1);
  c.buses[0].name = "base";
  c.buses[0].interface = "can0";
  c.axes = {testing::plannable_axis("left", 2), testing::plannable_axis("right", 3)};
  c.log.directory = dir;
  return c;
}

struct Service : ::testing::Test {
  std::string dir = ::testing::TempDir() + "control_service_test-" + std::to_string(::getpid());
  config::Config config = two_axes(dir);
  FakeCycle cycle{2};
  FakeLog log;
  FakeSdo sdo;
  FakeBuses buses;
  MoveLog moves{dir + "/moves.jsonl"};
  FakeSdo pp_sdo;
  Metrics metrics{{"left", "right"}, "can0"};
  std::vector<std::pair<ClientId, Json>> sent;
  bool stopping = false;
  std::unique_ptr<ControlService> service;
  MoveTracker::Reply reply() {
    return [this](ClientId c, const Json& id, const Json& body) { service->reply(c, id, body); };
  }
  BrakeSequencer brakes{config, cycle, sdo, log};
  HomingCoordinator homing{config, cycle, sdo, log, brakes, reply()};
  MoveTracker tracker{config, MoveTracker::Ports{cycle, pp_sdo, log, moves, metrics, reply(),
                                                 [this](const Json& e) { service->broadcast(e); }}};
  Identification identification{config, Identification::Ports{cycle, cycle, cycle, tracker, brakes, log, reply()}};

  void TearDown() override { std::filesystem::remove_all(dir); }
  void SetUp() override {
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    moves.open();
    service = std::make_unique<ControlService>(
        config,
        ControlService::Ports{cycle,
                              cycle,
                              [this](std::size_t) -> const Status& { return cycle.status(); },
                              buses,
                              brakes,
                              homing,
                              tracker,
                              identification,
                              moves,
                              log,
                              [this](ClientId c, const std::string& line) { sent.emplace_back(c, Json::parse(line)); },
                              [this] { return stopping; },
                              [] { return false; },
                              {},
                              {}});
  }
  // One request line from client 7; the answers it got.
  std::vector<Json> ask(const Json& request, ClientId client = 7) {
    const std::size_t before = sent.size();
    service->on_line(client, request.dump());
    std::vector<Json> out;
    for (std::size_t i = before; i < sent.size(); ++i) out.push_back(sent[i].second);
    return out;
  }
};

TEST_F(Service, status_garbage_and_a_blank_line) {
  const auto s = ask({{"id", 1}, {"cmd", "status"}});
  ASSERT_EQ(s.size(), 1U);
  EXPECT_TRUE(s[0].value("ok", false));
  EXPECT_EQ(s[0]["id"], 1);
  ASSERT_EQ(s[0]["axes"].size(), 2U);
  EXPECT_EQ(s[0]["axes"][1]["axis"], "right");
  EXPECT_EQ(s[0]["buses"][0]["interface"], "can0");
  service->on_line(7, "{\"cmd\": ");
  ASSERT_EQ(sent.size(), 2U);
  EXPECT_FALSE(sent.back().second.value("ok", true));
  service->on_line(7, "   ");
  EXPECT_EQ(sent.size(), 2U) << "a blank line is not answered";
  service->on_oversized(7);
  EXPECT_FALSE(sent.back().second.value("ok", true));
}

TEST_F(Service, a_move_goes_to_the_cycle_or_is_refused_with_why) {
  auto r = ask({{"id", 2}, {"cmd", "move"}, {"targets", {{"left", 1.0}}}, {"duration", 0.5}});
  ASSERT_EQ(r.size(), 1U);
  EXPECT_THAT(r[0].value("error", ""), HasSubstr("not enabled"));
  cycle.enable(0);
  cycle.full = true;
  r = ask({{"id", 3}, {"cmd", "move"}, {"targets", {{"left", 1.0}}}, {"duration", 0.5}});
  EXPECT_THAT(r[0].value("error", ""), HasSubstr("the cycle's command queue is full; try again"));
  cycle.full = false;
  r = ask({{"id", 4}, {"cmd", "move"}, {"targets", {{"left", 1.0}}}, {"duration", 0.5}, {"wait", true}});
  ASSERT_EQ(r.size(), 1U) << "accepted now, answered again at its end";
  EXPECT_TRUE(r[0].value("accepted", false));
  ASSERT_EQ(cycle.of(Command::Type::kMove).size(), 1U);
  Event e;
  e.type = Event::Type::kMoveFinished;
  e.move_id = cycle.of(Command::Type::kMove)[0].move_id;
  e.axis = 0;
  tracker.on_finished(e, cycle.status());
  ASSERT_EQ(sent.back().first, 7U);
  EXPECT_TRUE(sent.back().second.value("ok", false));
  EXPECT_EQ(sent.back().second["id"], 4);
}

TEST_F(Service, a_stopping_jouled_takes_only_status_energy_and_watch) {
  stopping = true;
  EXPECT_THAT(ask({{"id", 1}, {"cmd", "enable"}})[0].value("error", ""), HasSubstr("jouled is stopping"));
  EXPECT_TRUE(ask({{"id", 2}, {"cmd", "status"}})[0].value("ok", false));
  EXPECT_TRUE(ask({{"id", 3}, {"cmd", "energy"}})[0].value("ok", false));
  EXPECT_TRUE(cycle.commands.empty());
}

TEST_F(Service, an_enable_that_waits_is_answered_when_the_axes_are_there) {
  EXPECT_TRUE(ask({{"id", 5}, {"cmd", "enable"}, {"wait", true}}).empty());
  ASSERT_EQ(cycle.of(Command::Type::kEnable).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kEnable)[0].axes, 0b11U);
  cycle.enable(0);
  cycle.enable(1);
  service->update({});
  ASSERT_EQ(sent.size(), 1U);
  EXPECT_TRUE(sent[0].second.value("ok", false));
  EXPECT_EQ(sent[0].second["id"], 5);
}

TEST_F(Service, sdo_and_nmt_reach_the_buses_and_a_node_that_is_not_an_axis_is_refused) {
  EXPECT_TRUE(ask({{"id", 1}, {"cmd", "sdo-read"}, {"node", 2}, {"index", 0x1000}}).empty()) << "answered later";
  ASSERT_EQ(buses.sdo.size(), 1U);
  EXPECT_EQ(buses.sdo[0].index, 0x1000);
  EXPECT_THAT(ask({{"id", 2}, {"cmd", "sdo-read"}, {"node", 9}, {"index", 0x1000}})[0].value("error", ""),
              HasSubstr("node 9 is not an axis of this configuration"));
  buses.full = true;
  EXPECT_THAT(ask({{"id", 3}, {"cmd", "sdo-read"}, {"node", 2}, {"index", 0x1000}})[0].value("error", ""),
              HasSubstr("SDO requests waiting already"));
  EXPECT_TRUE(ask({{"id", 4}, {"cmd", "nmt"}, {"command", "reset"}, {"node", "all"}})[0].value("ok", false));
  ASSERT_EQ(buses.nmt.size(), 1U);
  EXPECT_EQ(buses.nmt[0], (std::pair<std::size_t, unsigned>{0, 0}));
}

TEST_F(Service, watchers_get_the_events_and_a_client_gone_is_forgotten) {
  EXPECT_TRUE(ask({{"id", "w"}, {"cmd", "watch"}, {"period_ms", 100}})[0].value("watching", false));
  service->broadcast({{"event", "enabled"}, {"axis", "left"}});
  EXPECT_EQ(sent.back().second["event"], "enabled");
  EXPECT_EQ(sent.back().second["id"], "w");
  service->update({});
  EXPECT_EQ(sent.back().second["event"], "status");
  service->on_close(7);
  EXPECT_EQ(buses.dropped, std::vector<ClientId>{7});
  const std::size_t n = sent.size();
  service->broadcast({{"event", "fault"}});
  EXPECT_EQ(sent.size(), n) << "no longer watching";
}

}  // namespace
}  // namespace joule::daemon
