// SPDX-License-Identifier: Apache-2.0
// The worker's homing on its own, against a fake cycle, SDO writer and log: the mode switches
// around the cycle's homing, refusals, a drive that refuses homing mode or does not go back,
// a full command queue and a full SDO queue, a drive that never gets ready, and the answers.
#include "joule/daemon/homing_coordinator.hpp"

#include <gtest/gtest.h>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::FakeCycle;
using testing::FakeLog;
using testing::FakeSdo;
using Clock = HomingCoordinator::Clock;
using Json = nlohmann::json;

config::Config axes() {
  config::Config c;
  c.axes.resize(2);
  c.axes[0].name = "lift";
  c.axes[0].node = 2;
  c.axes[0].homing = config::HomingConfig{};
  c.axes[0].homing->method = 17;
  c.axes[1].name = "wheel";  // no homing
  c.axes[1].node = 3;
  c.axes[1].mode = drives::StreamMode::kCsv;
  return c;
}

struct Homing : ::testing::Test {
  config::Config config = axes();
  FakeCycle cycle{2};
  FakeSdo sdo;
  FakeLog log;
  FakeSdo brake_sdo;
  BrakeSequencer brakes{config, cycle, brake_sdo, log};
  std::vector<std::pair<ClientId, Json>> replies;
  HomingCoordinator homing{
      config, cycle,  sdo,
      log,    brakes, [this](ClientId c, const Json&, const Json& body) { replies.emplace_back(c, body); }};
  Clock::time_point t{};
  void SetUp() override { cycle.enable(0); }
  void pass(std::chrono::milliseconds dt = 10ms) { homing.update(cycle.status(), t += dt, false); }
  // The oldest mode write: its value, completed as the drive answered it.
  std::int64_t answer(bool ok, std::string error = {}) {
    EXPECT_FALSE(sdo.queued.empty());
    if (sdo.queued.empty()) return -1;
    const SdoCompletion c = sdo.complete(ok, std::move(error));
    homing.written(c, t);
    return c.write.value;
  }
  Event finished(bool homed, double at) {
    Event e;
    e.type = Event::Type::kHomingFinished;
    e.axis = 0;
    e.result = homed ? MoveResult::kCompleted : MoveResult::kFault;
    e.measurement.final_position_rad = at;
    return e;
  }
};

TEST_F(Homing, an_axis_that_cannot_home_now_is_refused_with_why) {
  EXPECT_THROW(homing.request(0b10, 7, 1, cycle.status(), t), std::invalid_argument);
  cycle.axis(0).phase = Phase::kMoving;
  EXPECT_THROW(homing.request(0b01, 7, 1, cycle.status(), t), std::runtime_error);
  cycle.axis(0).phase = Phase::kHolding;
  cycle.axis(0).lost = true;
  EXPECT_THROW(homing.request(0b01, 7, 1, cycle.status(), t), std::runtime_error);
  cycle.axis(0).lost = false;
  cycle.disable(0);
  try {
    homing.request(0b01, 7, 1, cycle.status(), t);
    ADD_FAILURE() << "a disabled axis was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("not enabled"), std::string::npos) << e.what();
  }
  cycle.enable(0);
  homing.request(0b01, 7, 1, cycle.status(), t);
  EXPECT_TRUE(homing.homing(0));
  EXPECT_THROW(homing.request(0b01, 8, 2, cycle.status(), t), std::runtime_error) << "homing already";
}

TEST_F(Homing, homes_between_two_mode_switches_and_answers_with_the_position) {
  homing.request(0b01, 7, 1, cycle.status(), t);
  pass();
  ASSERT_EQ(sdo.queued.size(), 1U);
  EXPECT_EQ(sdo.queued[0].index, 0x6060);
  EXPECT_EQ(answer(true), 6);  // homing mode
  EXPECT_TRUE(cycle.of(Command::Type::kHome).empty());
  pass();
  ASSERT_EQ(cycle.of(Command::Type::kHome).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kHome)[0].axes, 0b01U);
  cycle.axis(0).phase = Phase::kHoming;
  homing.on_event(finished(true, 0.25), t);
  EXPECT_EQ(answer(true), 8);  // back to csp
  pass();
  ASSERT_EQ(cycle.of(Command::Type::kHomeDone).size(), 1U);
  EXPECT_TRUE(cycle.of(Command::Type::kHomeDone)[0].ok);
  pass();
  EXPECT_TRUE(replies.empty()) << "answered once the status shows the axis out of homing";
  cycle.axis(0).phase = Phase::kHolding;
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].first, 7U);
  EXPECT_TRUE(replies[0].second.value("ok", false)) << replies[0].second.dump();
  EXPECT_DOUBLE_EQ(replies[0].second["axes"][0]["position_rad"].get<double>(), 0.25);
  EXPECT_FALSE(homing.homing(0));
  EXPECT_TRUE(log.has(Priority::kNotice, "homed (method 17)"));
}

TEST_F(Homing, a_drive_that_refuses_homing_mode_is_switched_back_and_the_answer_says_why) {
  homing.request(0b01, 7, 1, cycle.status(), t);
  pass();
  EXPECT_EQ(answer(false, "SDO abort 0x06090030"), 6);
  EXPECT_EQ(answer(true), 8) << "whatever it did, back to streaming";
  pass();
  ASSERT_EQ(cycle.of(Command::Type::kHomeDone).size(), 1U);
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_FALSE(replies[0].second.value("ok", true));
  EXPECT_NE(replies[0].second["axes"][0].value("error", "").find("refused homing mode"), std::string::npos);
  EXPECT_TRUE(cycle.of(Command::Type::kHome).empty()) << "the cycle never homed it";
}

TEST_F(Homing, a_drive_that_does_not_go_back_is_named_and_stays_unhomed) {
  homing.request(0b01, std::nullopt, nullptr, cycle.status(), t);
  pass();
  answer(true);
  pass();
  homing.on_event(finished(true, 0.0), t);
  answer(false, "SDO timeout");
  pass();
  ASSERT_EQ(cycle.of(Command::Type::kHomeDone).size(), 1U);
  EXPECT_FALSE(cycle.of(Command::Type::kHomeDone)[0].ok) << "the cycle keeps it unhomed";
  pass();
  EXPECT_TRUE(replies.empty()) << "homing on start-up: nobody to answer";
  EXPECT_TRUE(log.has(Priority::kError, "did not go back to csp"));
}

TEST_F(Homing, a_full_command_queue_is_retried_then_the_homing_fails_and_the_mode_goes_back) {
  homing.request(0b01, 7, 1, cycle.status(), t);
  pass();
  answer(true);
  cycle.full = true;
  for (int i = 0; i < 10; ++i) pass(1s);
  EXPECT_TRUE(homing.homing(0)) << "still retried";
  EXPECT_TRUE(sdo.queued.empty());
  pass(6s);
  EXPECT_EQ(answer(true), 8);
  cycle.full = false;
  pass();
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_NE(replies[0].second["axes"][0].value("error", "").find("command queue stayed full"), std::string::npos);
}

TEST_F(Homing, a_full_sdo_queue_or_a_drive_never_ready_fails_the_homing) {
  sdo.full = true;
  homing.request(0b01, 7, 1, cycle.status(), t);
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_NE(replies[0].second["axes"][0].value("error", "").find("cannot queue the switch to homing mode"),
            std::string::npos);
  sdo.full = false;
  cycle.axis(0).phase = Phase::kStopping;
  homing.start(0b01, 7, 2, t);
  for (int i = 0; i < 14; ++i) pass(1s);
  EXPECT_EQ(replies.size(), 1U);
  pass(2s);
  ASSERT_EQ(replies.size(), 2U);
  EXPECT_NE(replies[1].second["axes"][0].value("error", "").find("not ready to home within 15 s"), std::string::npos);
}

TEST_F(Homing, a_client_that_went_away_is_not_answered_and_a_stop_ends_waiting_homings) {
  cycle.axis(0).phase = Phase::kStopping;  // not ready yet
  homing.start(0b01, 7, 1, t);
  homing.forget(7);
  homing.update(cycle.status(), t += 10ms, true);
  EXPECT_FALSE(homing.homing(0));
  EXPECT_TRUE(replies.empty());
  EXPECT_TRUE(log.has(Priority::kError, "homing failed: jouled is stopping"));
}

}  // namespace
}  // namespace joule::daemon
