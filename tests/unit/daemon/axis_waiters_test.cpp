// SPDX-License-Identifier: Apache-2.0
// Clients waiting for axes: answered when they get there, at the first failure with why, or at
// the deadline; a client that went away is never answered.
#include "joule/daemon/axis_waiters.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::FakeCycle;
using ::testing::HasSubstr;
using Json = nlohmann::json;
using Until = AxisWaiters::Until;

struct Waiters : ::testing::Test {
  config::Config config;
  FakeCycle cycle{2};
  std::vector<std::pair<ClientId, Json>> replies;
  AxisWaiters waiters{config, [this](ClientId c, const Json&, const Json& b) { replies.emplace_back(c, b); }};
  AxisWaiters::Clock::time_point t{};
  void SetUp() override {
    config.axes.resize(2);
    config.axes[0].name = "left";
    config.axes[1].name = "right";
  }
  void pass(std::chrono::milliseconds dt = 10ms) { waiters.update(cycle.status(), t += dt); }
};

TEST_F(Waiters, an_enable_is_answered_once_every_axis_is_enabled_and_at_rest) {
  waiters.add(Until::kEnabled, 7, 1, 0b11, t + kEnableWait);
  cycle.enable(0);
  pass();
  EXPECT_TRUE(replies.empty());
  cycle.enable(1);
  cycle.axis(1).phase = Phase::kStopping;  // a motor that turned when it was enabled: ramped down first
  pass();
  EXPECT_TRUE(replies.empty());
  cycle.axis(1).phase = Phase::kHolding;
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_TRUE(replies[0].second.value("ok", false));
  EXPECT_EQ(waiters.size(), 0U);
}

TEST_F(Waiters, a_failed_enable_is_answered_at_once_with_the_state_and_error_code) {
  waiters.add(Until::kEnabled, 7, 1, 0b10, t + kEnableWait);
  cycle.axis(1).enable = drives::EnableStatus::kFailed;
  cycle.axis(1).state = drives::State::kFault;
  cycle.axis(1).last_error_code = 0x5530;
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_THAT(replies[0].second.value("error", ""),
              HasSubstr("axis 'right' cannot be enabled (state Fault, error code 0x5530)"));
}

TEST_F(Waiters, a_disable_and_a_stop_wait_for_their_state_and_time_out_with_a_reason) {
  cycle.enable(0);
  cycle.axis(0).phase = Phase::kMoving;
  waiters.add(Until::kDisabled, 7, 1, 0b01, t + 1s);
  waiters.add(Until::kHolding, 8, 2, 0b01, t + 1s);
  pass();
  EXPECT_TRUE(replies.empty());
  cycle.axis(0).phase = Phase::kHolding;
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].first, 8U) << "the stop";
  pass(1s);
  ASSERT_EQ(replies.size(), 2U);
  EXPECT_EQ(replies[1].second.value("error", ""), "timed out waiting for the axes");
}

TEST_F(Waiters, a_client_that_went_away_is_not_answered) {
  waiters.add(Until::kDisabled, 7, 1, 0b01, t + 1s);
  waiters.add(Until::kDisabled, 8, 2, 0b01, t + 1s);
  waiters.forget(7);
  pass();
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].first, 8U);
}

}  // namespace
}  // namespace joule::daemon
