// SPDX-License-Identifier: Apache-2.0
// The cycle's news as journal entries and watchers' events: each kind with its priority,
// MESSAGE_ID and event name; floods through the limiter; a lost heartbeat counted; the events
// that are work (moves, homing, boot-ups) left to the daemon.
#include "joule/daemon/event_reporter.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using testing::FakeLog;
using ::testing::HasSubstr;
using Json = nlohmann::json;

struct Reporter : ::testing::Test {
  config::Config config;
  FakeLog log;
  Metrics metrics{{"lift", "wheel"}, "can0"};
  std::vector<Json> events;
  EventReporter reporter{config, log, metrics, [this](const Json& e) { events.push_back(e); }};
  void SetUp() override {
    config.buses.resize(1);
    config.buses[0].name = "base";
    config.buses[0].interface = "can0";
    config.axes.resize(2);
    config.axes[0].name = "lift";
    config.axes[0].node = 2;
    config.axes[1].name = "wheel";
    config.axes[1].node = 3;
  }
  Event event(Event::Type type, std::uint8_t axis = 0) {
    Event e;
    e.type = type;
    e.axis = axis;
    return e;
  }
};

TEST_F(Reporter, each_kind_of_news_has_its_priority_message_id_and_event) {
  struct Case {
    Event::Type type;
    Priority priority;
    std::string_view id;
    const char* event;
    const char* text;
  };
  const Case cases[] = {
      {Event::Type::kEnabled, Priority::kInfo, message_id::kEnabled, "enabled", "Operation Enabled"},
      {Event::Type::kHeartbeatLost, Priority::kError, message_id::kHeartbeatLost, "heartbeat-lost", "heartbeat lost"},
      {Event::Type::kHeartbeatRecovered, Priority::kInfo, message_id::kHeartbeatBack, "heartbeat-recovered",
       "heartbeat back"},
      {Event::Type::kFeedbackLost, Priority::kError, message_id::kFeedbackLost, "feedback-lost", "feedback lost"},
      {Event::Type::kTwoSources, Priority::kCritical, message_id::kTwoSources, "two-sources",
       "two nodes answer as node 3"},
      {Event::Type::kQuickStop, Priority::kWarning, message_id::kQuickStop, "quick-stop", "Quick Stop"},
      {Event::Type::kQuickStopRested, Priority::kNotice, message_id::kQuickStop, "quick-stop-rested", "at rest"},
      {Event::Type::kEnabledJump, Priority::kError, message_id::kPositionJump, "position-jump", "enabled drive"},
      {Event::Type::kPositionJump, Priority::kWarning, message_id::kPositionJump, "position-jump", "a reboot"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.event);
    log.lines.clear();
    events.clear();
    ASSERT_TRUE(reporter.report(event(c.type, 1)));
    ASSERT_EQ(log.lines.size(), 1U);
    EXPECT_EQ(log.lines[0].priority, c.priority);
    EXPECT_EQ(log.lines[0].fields.message_id, c.id);
    EXPECT_EQ(log.lines[0].fields.axis, "wheel");
    EXPECT_EQ(log.lines[0].fields.node, 3);
    EXPECT_THAT(log.lines[0].message, HasSubstr(c.text));
    EXPECT_THAT(log.lines[0].message, HasSubstr("axis 'wheel' (node 3)"));
    ASSERT_EQ(events.size(), 1U);
    EXPECT_EQ(events[0]["event"], c.event);
  }
  EXPECT_THAT(metrics.render(Status{}), HasSubstr("heartbeat"));
}

TEST_F(Reporter, emcy_faults_and_rejected_feedback_go_through_the_limiter_with_their_codes) {
  Event emcy = event(Event::Type::kEmcy);
  emcy.error_code = 0x2310;
  emcy.count = 4;
  ASSERT_TRUE(reporter.report(emcy));
  EXPECT_EQ(log.lines.back().fields.emcy, 0x2310);
  EXPECT_THAT(log.lines.back().message, HasSubstr("EMCY 0x2310"));
  EXPECT_THAT(log.lines.back().message, HasSubstr("(4 in one cycle)"));
  EXPECT_EQ(events.back()["count"], 4);
  Event fault = event(Event::Type::kDriveFault);
  fault.error_code = 0x5530;
  ASSERT_TRUE(reporter.report(fault));
  EXPECT_EQ(log.lines.back().priority, Priority::kError);
  EXPECT_EQ(events.back()["error_code"], "0x5530");
  Event rejected = event(Event::Type::kFeedbackRejected);
  rejected.count = 7;
  ASSERT_TRUE(reporter.report(rejected));
  EXPECT_THAT(log.lines.back().message, HasSubstr("7 so far"));
}

TEST_F(Reporter, the_bus_and_another_master_name_the_interface) {
  Event down = event(Event::Type::kBusChanged);
  down.bus = 0;
  down.bus_state = BusState::kBusOff;
  ASSERT_TRUE(reporter.report(down));
  EXPECT_EQ(log.lines.back().priority, Priority::kCritical);
  EXPECT_THAT(log.lines.back().message, HasSubstr("can0 is bus-off"));
  EXPECT_EQ(events.back()["state"], std::string(to_string(BusState::kBusOff)));
  Event other = event(Event::Type::kOtherMaster);
  other.cob_id = 0x080;
  ASSERT_TRUE(reporter.report(other));
  EXPECT_THAT(log.lines.back().message, HasSubstr("another master on can0: a SYNC (COB-ID 0x080)"));
}

TEST_F(Reporter, work_for_the_daemon_and_an_unknown_axis_are_not_reported) {
  for (Event::Type t : {Event::Type::kMoveFinished, Event::Type::kMoveRefused, Event::Type::kBooted,
                        Event::Type::kHomingFinished, Event::Type::kShutdownComplete}) {
    EXPECT_FALSE(reporter.report(event(t)));
  }
  EXPECT_FALSE(reporter.report(event(Event::Type::kEnabled, 9)));
  EXPECT_TRUE(log.lines.empty());
  EXPECT_TRUE(events.empty());
}

}  // namespace
}  // namespace joule::daemon
