// SPDX-License-Identifier: Apache-2.0
// The moves on their way, on their own: every axis's end to one answer, the records in
// moves.jsonl, the metrics and the journal; a refusal by one bus's cycle (the other buses' axes
// stopped, through a full queue too); a moves.jsonl that cannot be written; clients gone.
#include "joule/daemon/move_tracker.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using testing::FakeCycle;
using testing::FakeLog;
using testing::FakeSdo;
using ::testing::HasSubstr;
using Json = nlohmann::json;

config::Config two_buses() {
  config::Config c;
  c.buses.resize(2);
  c.buses[0].interface = "vcan0";
  c.buses[1].interface = "vcan1";
  c.axes.resize(3);
  const char* names[] = {"left", "right", "arm"};
  for (std::size_t i = 0; i < 3; ++i) {
    c.axes[i].name = names[i];
    c.axes[i].node = static_cast<unsigned>(2 + i);
    c.axes[i].bus = i == 2 ? 1 : 0;
  }
  return c;
}

PlannedMove plan(std::initializer_list<std::size_t> axes) {
  const config::Config c = two_buses();
  PlannedMove m;
  m.duration_s = 1.0;
  for (std::size_t i : axes) {
    PlannedAxis p;
    p.index = i;
    p.name = c.axes[i].name;
    p.node = static_cast<canopen::NodeId>(c.axes[i].node);
    p.plan = profiles::plan_move(profiles::Kind::kTrapezoid, 1.0, 1.0);
    p.predicted.copper_j = 0.5;
    p.predicted.electrical_j = 0.6;
    p.target_rad = 1.0;
    m.axes.push_back(p);
  }
  return m;
}

Event finished(std::uint32_t move, std::size_t axis, MoveResult result = MoveResult::kCompleted,
               Reason reason = Reason::kNone) {
  Event e;
  e.type = Event::Type::kMoveFinished;
  e.move_id = move;
  e.axis = static_cast<std::uint8_t>(axis);
  e.result = result;
  e.reason = reason;
  e.measurement.copper_j = 0.52;
  e.measurement.electrical_j = 0.61;
  e.measurement.final_position_rad = 1.0;
  return e;
}

Event refusal(std::uint32_t move, std::size_t axis, Reason reason = Reason::kNotEnabled) {
  Event e;
  e.type = Event::Type::kMoveRefused;
  e.move_id = move;
  e.axis = static_cast<std::uint8_t>(axis);
  e.reason = reason;
  return e;
}

struct Tracker : ::testing::Test {
  config::Config config = two_buses();
  std::string path = ::testing::TempDir() + "move_tracker_test-" + std::to_string(::getpid()) + ".jsonl";
  FakeCycle cycle{3};
  FakeLog log;
  MoveLog moves{path};
  FakeSdo sdo;
  Metrics metrics{{"left", "right", "arm"}, std::vector<std::string>{"vcan0", "vcan1"}};
  std::vector<std::pair<ClientId, Json>> replies;
  std::vector<Json> events;
  std::vector<std::pair<std::uint32_t, std::string>> ended;
  // The tracker's ports, its records going to `to`.
  MoveTracker::Ports ports(MoveLog& to) {
    return {cycle,
            sdo,
            log,
            to,
            metrics,
            [this](ClientId c, const Json&, const Json& b) { replies.emplace_back(c, b); },
            [this](const Json& e) { events.push_back(e); }};
  }
  MoveTracker tracker{config, ports(moves)};
  void SetUp() override {
    std::filesystem::remove(path);
    moves.open();
    tracker.on_ended([this](std::uint32_t m, const std::vector<MoveRecord>& r, const std::string& why) {
      ended.emplace_back(m, r.empty() ? "refused: " + why : std::to_string(r.size()) + " records");
    });
  }
  void TearDown() override { std::filesystem::remove(path); }
  std::vector<Json> lines() {
    std::ifstream in(path);
    std::vector<Json> out;
    for (std::string l; std::getline(in, l);) out.push_back(Json::parse(l));
    return out;
  }
};

TEST_F(Tracker, every_axis_end_makes_one_answer_one_line_each_and_the_journal_entries) {
  const std::uint32_t id = tracker.next_id();
  ASSERT_TRUE(tracker.submit(plan({0, 1}), id, {}));
  ASSERT_EQ(cycle.of(Command::Type::kMove).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kMove)[0].start_at, std::chrono::steady_clock::time_point{}) << "one bus: at once";
  tracker.track(id, plan({0, 1}), 7, 1);
  tracker.on_finished(finished(id, 0), cycle.status());
  EXPECT_TRUE(replies.empty());
  EXPECT_TRUE(tracker.tracking(id));
  tracker.on_finished(finished(id, 1, MoveResult::kFault, Reason::kFollowingError), cycle.status());
  EXPECT_FALSE(tracker.tracking(id));
  ASSERT_EQ(replies.size(), 1U);
  const Json& a = replies[0].second;
  EXPECT_FALSE(a.value("ok", true)) << "one axis faulted";
  ASSERT_EQ(a["records"].size(), 2U);
  EXPECT_EQ(a["records"][0]["result"], "completed");
  EXPECT_EQ(a["records"][1]["result"], "fault");
  EXPECT_EQ(a["records"][1]["reason"], std::string(to_string(Reason::kFollowingError)));
  ASSERT_EQ(lines().size(), 2U);
  EXPECT_EQ(lines()[1]["axis"], "right");
  ASSERT_EQ(events.size(), 1U);
  EXPECT_EQ(events[0]["event"], "move");
  ASSERT_EQ(log.lines.size(), 2U);
  EXPECT_EQ(log.lines[0].priority, Priority::kInfo);
  EXPECT_EQ(log.lines[1].priority, Priority::kWarning);
  EXPECT_EQ(log.lines[1].fields.result, "fault");
  EXPECT_EQ(log.lines[1].fields.move, id);
  EXPECT_THAT(log.lines[0].message, HasSubstr("copper 0.52 J measured, 0.5 J predicted"));
  EXPECT_THAT(metrics.render(cycle.status()), HasSubstr("result=\"fault\""));
  EXPECT_EQ(ended.size(), 1U);
}

TEST_F(Tracker, a_move_over_two_buses_starts_at_one_instant_and_a_refusal_stops_the_other_bus) {
  const std::uint32_t id = tracker.next_id();
  const auto now = std::chrono::steady_clock::time_point{} + std::chrono::seconds{10};
  ASSERT_TRUE(tracker.submit(plan({0, 2}), id, now));
  EXPECT_GT(cycle.of(Command::Type::kMove)[0].start_at, now);
  tracker.track(id, plan({0, 2}), 7, 1);
  tracker.on_refused(refusal(id, 2, Reason::kFeedbackLost));
  ASSERT_EQ(cycle.of(Command::Type::kStop).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kStop)[0].axes, 0b001U) << "the other bus's axis";
  EXPECT_TRUE(replies.empty());
  tracker.on_finished(finished(id, 0, MoveResult::kStopped), cycle.status());
  ASSERT_EQ(replies.size(), 1U);
  const Json& a = replies[0].second;
  EXPECT_FALSE(a.value("ok", true));
  EXPECT_THAT(a.value("error", ""), HasSubstr("move refused by the cycle: axis 'arm'"));
  ASSERT_EQ(a["refused"].size(), 1U);
  EXPECT_EQ(a["refused"][0]["axis"], "arm");
  ASSERT_EQ(lines().size(), 1U) << "what ran is logged, the refused axis is not";
  EXPECT_EQ(lines()[0]["result"], "stopped");
}

TEST_F(Tracker, a_move_refused_before_any_axis_ran_is_answered_and_logged_nowhere) {
  const std::uint32_t id = tracker.next_id();
  tracker.track(id, plan({0, 1}), 7, 1);
  cycle.full = true;
  tracker.on_refused(refusal(id, 1, Reason::kTwoSources));
  EXPECT_TRUE(cycle.commands.empty()) << "nothing else to stop";
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_FALSE(replies[0].second.value("ok", true));
  EXPECT_TRUE(lines().empty());
  ASSERT_EQ(ended.size(), 1U);
  EXPECT_THAT(ended[0].second, HasSubstr("refused: move refused by the cycle"));
}

TEST_F(Tracker, a_full_queue_for_the_other_buses_stop_is_logged) {
  const std::uint32_t id = tracker.next_id();
  tracker.track(id, plan({0, 2}), 7, 1);
  cycle.full = true;
  tracker.on_refused(refusal(id, 0));
  EXPECT_TRUE(log.has(Priority::kError, "cannot stop its other axes"));
  tracker.on_finished(finished(id, 2), cycle.status());
  EXPECT_EQ(replies.size(), 1U) << "the move ends with the other axis's own end";
}

TEST_F(Tracker, a_moves_file_that_cannot_be_written_is_said_in_the_answer_and_nothing_is_lost) {
  MoveLog full("/dev/full");
  full.open();
  MoveTracker t{config, ports(full)};
  t.track(1, plan({0}), 7, 1);
  t.on_finished(finished(1, 0), cycle.status());
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_THAT(replies[0].second.value("log_error", ""), HasSubstr("cannot write /dev/full"));
  EXPECT_EQ(full.held(), 1U);
  EXPECT_EQ(full.last(1).size(), 1U) << "the record is in the history";
  EXPECT_TRUE(log.has(Priority::kError, "cannot write /dev/full"));
}

TEST_F(Tracker, a_client_gone_is_not_answered_and_a_stopping_jouled_tells_those_waiting) {
  tracker.track(1, plan({0}), 7, 1);
  tracker.track(2, plan({1}), 8, 2);
  tracker.forget(7);
  tracker.on_finished(finished(1, 0), cycle.status());
  EXPECT_TRUE(replies.empty());
  EXPECT_EQ(lines().size(), 1U) << "logged all the same";
  tracker.abandon("jouled stopped before the move ended");
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].first, 8U);
  EXPECT_EQ(replies[0].second.value("error", ""), "jouled stopped before the move ended");
  tracker.on_finished(finished(99, 0), cycle.status());  // not tracked: nothing
  EXPECT_EQ(replies.size(), 1U);
}

TEST_F(Tracker, a_bus_that_went_down_is_named_in_the_reason) {
  tracker.track(1, plan({2}), 7, 1);
  cycle.axis(2).bus = BusState::kBusOff;
  tracker.on_finished(finished(1, 2, MoveResult::kFault, Reason::kBusDown), cycle.status());
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].second["records"][0]["reason"], "vcan1 is bus-off");
}

// mode pp: a move goes to the cycle only once every PP axis's trapezoid (0x6081, 0x6083, 0x6084)
// is written; a write that fails ends it refused with the object and why; a stop while the
// writes are under way keeps it from starting; an axis being written to takes no other move.
TEST_F(Tracker, a_pp_move_starts_once_its_trapezoids_are_written_and_never_after_a_stop) {
  auto pp_plan = [] {
    PlannedMove m = plan({0, 1});
    m.axes[0].drive_profile = PlannedAxis::DriveProfile{1000, 3000, 3000, 0, 1.0, std::nullopt};
    return m;
  };
  const std::uint32_t id = tracker.next_id();
  ASSERT_TRUE(tracker.submit(pp_plan(), id, {}));
  tracker.track(id, pp_plan(), 7, 1);
  EXPECT_TRUE(cycle.of(Command::Type::kMove).empty()) << "not before its trapezoid is in the drive";
  ASSERT_EQ(sdo.queued.size(), 4U);
  EXPECT_EQ(sdo.queued[0].index, 0x6081);
  EXPECT_EQ(sdo.queued[0].value, 1000);
  EXPECT_EQ(sdo.queued[1].index, 0x6083);
  EXPECT_EQ(sdo.queued[2].index, 0x6084);
  EXPECT_EQ(sdo.queued[2].axis, 0U);
  EXPECT_EQ(sdo.queued[3].index, 0x6086) << "the linear ramp again (after an S-curve, say)";
  EXPECT_EQ(sdo.queued[3].value, 0);
  EXPECT_THAT(tracker.loading(0), ::testing::HasSubstr("is busy"));
  EXPECT_EQ(tracker.loading(1), "");
  tracker.written(sdo.complete(true), {});
  tracker.written(sdo.complete(true), {});
  tracker.written(sdo.complete(true), {});
  EXPECT_TRUE(cycle.of(Command::Type::kMove).empty());
  // A drive without 0x6086 has the linear ramp only: that abort is no failure.
  tracker.written(sdo.complete(false, "SDO abort 0x06020000 (object does not exist)", 0x06020000), {});
  ASSERT_EQ(cycle.of(Command::Type::kMove).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kMove)[0].move_id, id);
  EXPECT_EQ(tracker.loading(0), "");

  // A write the drive refuses: the move ends refused, naming the object.
  const std::uint32_t bad = tracker.next_id();
  ASSERT_TRUE(tracker.submit(pp_plan(), bad, {}));
  tracker.track(bad, pp_plan(), 8, 2);
  tracker.written(sdo.complete(false, "SDO abort 0x06090030 (value range of parameter exceeded)", 0x06090030), {});
  while (!sdo.queued.empty()) tracker.written(sdo.complete(true), {});
  EXPECT_EQ(cycle.of(Command::Type::kMove).size(), 1U);
  ASSERT_FALSE(replies.empty());
  EXPECT_FALSE(replies.back().second.value("ok", true));
  EXPECT_THAT(replies.back().second.value("error", ""),
              ::testing::HasSubstr("(0x6081:00) failed: SDO abort 0x06090030"));
  EXPECT_FALSE(tracker.tracking(bad));

  // A stop while its writes are under way: it never starts.
  const std::uint32_t stopped = tracker.next_id();
  ASSERT_TRUE(tracker.submit(pp_plan(), stopped, {}));
  tracker.track(stopped, pp_plan(), 9, 3);
  tracker.cancel_loading(AxisMask{2}, "stopped before it started");
  while (!sdo.queued.empty()) tracker.written(sdo.complete(true), {});
  EXPECT_EQ(cycle.of(Command::Type::kMove).size(), 1U);
  EXPECT_THAT(replies.back().second.value("error", ""), ::testing::HasSubstr("stopped before it started"));
  EXPECT_FALSE(tracker.tracking(stopped));
}

// An S-curve on the drive's jerk-limited ramp: 0x6086 = 3 and the jerk to each of the drive's
// profile jerks; a drive that lacks 0x6086 then refuses the move, naming it.
TEST_F(Tracker, a_pp_s_curve_writes_the_jerk_limited_ramp_and_its_jerk_to_every_profile_jerk) {
  auto s_curve = [] {
    PlannedMove m = plan({0});
    m.axes[0].drive_profile = PlannedAxis::DriveProfile{1000, 3000, 3000, 90000, 1.0, std::nullopt};
    return m;
  };
  config.axes[0].profile_jerk_subs = 2;  // the tracker reads the config it was given
  MoveTracker& jerk_tracker = tracker;
  const std::uint32_t id = jerk_tracker.next_id();
  ASSERT_TRUE(jerk_tracker.submit(s_curve(), id, {}));
  jerk_tracker.track(id, s_curve(), 7, 1);
  ASSERT_EQ(sdo.queued.size(), 6U);
  EXPECT_EQ(sdo.queued[3].index, 0x6086);
  EXPECT_EQ(sdo.queued[3].value, 3);
  EXPECT_EQ(sdo.queued[3].type, canopen::DataType::kInteger16);
  for (std::size_t k : {4U, 5U}) {
    EXPECT_EQ(sdo.queued[k].index, 0x60A4);
    EXPECT_EQ(sdo.queued[k].sub, k - 3);
    EXPECT_EQ(sdo.queued[k].value, 90000);
  }
  for (int k = 0; k < 3; ++k) jerk_tracker.written(sdo.complete(true), {});
  jerk_tracker.written(sdo.complete(false, "SDO abort 0x06020000 (object does not exist)", 0x06020000), {});
  while (!sdo.queued.empty()) jerk_tracker.written(sdo.complete(true), {});
  EXPECT_TRUE(cycle.of(Command::Type::kMove).empty());
  ASSERT_FALSE(replies.empty());
  EXPECT_THAT(replies.back().second.value("error", ""), ::testing::HasSubstr("(0x6086:00) failed"));
}

}  // namespace
}  // namespace joule::daemon
