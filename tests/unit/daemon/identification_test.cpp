// SPDX-License-Identifier: Apache-2.0
// Identification on its own: the excitation moves through a real MoveTracker into a fake cycle,
// samples of a known motor fed as the cycle would queue them (with holes), the fit, its files
// and `apply`; the refusals, an excitation that faults, a client gone and a full queue.
#include "joule/daemon/identification.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using testing::FakeCycle;
using testing::FakeLog;
using testing::FakeSdo;
using ::testing::HasSubstr;
using Json = nlohmann::json;

config::Config one_axis(const std::string& dir) {
  config::Config c;
  c.buses.resize(1);
  c.buses[0].interface = "vcan0";
  c.buses[0].sync_period = std::chrono::milliseconds{2};
  c.axes.push_back(testing::plannable_axis("lift", 2));
  config::AxisConfig& a = c.axes[0];
  a.limits.position_min_rad = -5;
  a.limits.position_max_rad = 5;
  c.log.directory = dir;
  return c;
}

struct Identify : ::testing::Test {
  std::string dir = ::testing::TempDir() + "identification_test-" + std::to_string(::getpid());
  config::Config config = one_axis(dir);
  FakeCycle cycle{1};
  FakeLog log;
  MoveLog moves{dir + "/moves.jsonl"};
  FakeSdo pp_sdo;
  Metrics metrics{{"lift"}, "vcan0"};
  std::vector<Json> replies;
  MoveTracker::Reply reply = [this](ClientId, const Json&, const Json& b) { replies.push_back(b); };
  MoveTracker tracker{config, MoveTracker::Ports{cycle, pp_sdo, log, moves, metrics, reply, [](const Json&) {}}};
  FakeSdo brake_sdo;
  BrakeSequencer brakes{config, cycle, brake_sdo, log};
  Identification id{config, Identification::Ports{cycle, cycle, cycle, tracker, brakes, log, reply}};
  std::uint64_t feedback = 100;

  void TearDown() override { std::filesystem::remove_all(dir); }
  void SetUp() override {
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    moves.open();
    tracker.on_ended([this](std::uint32_t m, const std::vector<MoveRecord>& r, const std::string& why) {
      id.on_move_ended(m, r, why);
    });
    cycle.enable(0);
  }
  protocol::Identify request(double travel = 1.0, bool apply = false) {
    protocol::Identify r;
    r.axis = 0;
    r.travel_rad = travel;
    r.apply = apply;
    return r;
  }
  // The cycle ends the last move it took, as it ran.
  void end_move(MoveResult result = MoveResult::kCompleted, Reason reason = Reason::kNone) {
    const Command c = cycle.of(Command::Type::kMove).back();
    Event e;
    e.type = Event::Type::kMoveFinished;
    e.move_id = c.move_id;
    e.axis = 0;
    e.result = result;
    e.reason = reason;
    tracker.on_finished(e, cycle.status());
  }
  // 2 s of a motor J·α + b·ω + τc·sign(ω) + τL at 2 ms, turning at several frequencies; every
  // 97th sample lost (a hole, not a shift).
  void feed(double J, double b, double tc, double load) {
    for (int k = 0; k < 1000; ++k, ++feedback) {
      if (k % 97 == 50) continue;
      const double t = k * 0.002;
      double p = 0, v = 0, acc = 0;
      for (const double w : {3.0, 7.0, 13.0}) {
        p += 0.3 * std::sin(w * t);
        v += 0.3 * w * std::cos(w * t);
        acc -= 0.3 * w * w * std::sin(w * t);
      }
      TraceSample s;
      s.axis = 0;
      s.feedback = feedback;
      s.position_rad = p;
      s.current_a = (J * acc + b * v + tc * (v > 0 ? 1 : v < 0 ? -1 : 0) + load) / 0.1;
      s.current_mean_a = s.current_a;
      id.on_sample(s);
    }
  }
};

TEST_F(Identify, an_axis_that_cannot_be_identified_now_is_refused_with_why) {
  cycle.axis(0).homed = false;
  EXPECT_THROW(id.request(request(), 7, 1), std::runtime_error);
  cycle.axis(0).homed = true;
  cycle.axis(0).phase = Phase::kMoving;
  EXPECT_THROW(id.request(request(), 7, 1), std::runtime_error);
  cycle.axis(0).phase = Phase::kHolding;
  cycle.axis(0).position_rad = cycle.axis(0).reference_rad = 4.5;
  try {
    id.request(request(1.0), 7, 1);  // 5.5 is past the limit, 3.5 is not: back is fine
    id.abort("test");
    id.request(request(10.0), 7, 1);
    ADD_FAILURE() << "a travel past both limits was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("leaves the position limits"));
  }
  cycle.axis(0).position_rad = cycle.axis(0).reference_rad = 0;
  id.request(request(), 7, 1);
  EXPECT_THROW(id.request(request(), 8, 2), std::runtime_error) << "one at a time";
  config.axes[0].motor.model.torque_constant_nm_a = 0;
  id.abort("test");
  EXPECT_THROW(id.request(request(), 7, 1), std::runtime_error);
  EXPECT_EQ(cycle.sampled, 0U) << "nothing sampled after a refusal or an abort";
}

TEST_F(Identify, eight_excitation_moves_then_the_fit_its_files_and_apply) {
  id.request(request(1.0, true), 7, 1);
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_TRUE(replies[0].value("accepted", false));
  EXPECT_EQ(cycle.sampled, 0b1U);
  for (int m = 0; m < 8; ++m) {
    ASSERT_EQ(cycle.of(Command::Type::kMove).size(), static_cast<std::size_t>(m + 1));
    if (m == 0) feed(2e-4, 1e-4, 0.002, 0.001);
    end_move();
  }
  EXPECT_EQ(cycle.of(Command::Type::kMove).size(), 8U);
  ASSERT_EQ(replies.size(), 2U) << "the accepted answer and the fit";
  const Json& f = replies[1];
  ASSERT_TRUE(f.value("ok", false)) << f.dump();
  EXPECT_NEAR(f["inertia_kg_m2"].get<double>(), 2e-4, 2e-6) << f.dump();
  EXPECT_NEAR(f["viscous_nm_s_rad"].get<double>(), 1e-4, 2.5e-5);  // the fit's smoothing: not this test's subject
  EXPECT_TRUE(f.value("applied", false));
  EXPECT_NEAR(config.axes[0].motor.model.inertia_kg_m2, 2e-4, 2e-6) << "the planner's model replaced";
  EXPECT_TRUE(std::filesystem::exists(dir + "/identify-lift.csv"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/identify-lift.svg"));
  EXPECT_EQ(f.value("samples_csv", ""), dir + "/identify-lift.csv");
  EXPECT_EQ(cycle.sampled, 0U);
  EXPECT_FALSE(id.active());
}

TEST_F(Identify, an_excitation_that_faults_abandons_it_and_says_why) {
  id.request(request(), 7, 1);
  end_move();
  end_move(MoveResult::kFault, Reason::kFollowingError);
  ASSERT_EQ(replies.size(), 2U);
  EXPECT_THAT(replies[1].value("error", ""), HasSubstr("an excitation move ended early (fault: "));
  EXPECT_FALSE(id.active());
  EXPECT_EQ(cycle.sampled, 0U);
  EXPECT_TRUE(cycle.of(Command::Type::kStop).empty()) << "the faulted move has ended already";
}

TEST_F(Identify, a_client_gone_stops_the_move_and_a_full_queue_is_logged) {
  id.request(request(), 7, 1);
  id.forget(8);
  EXPECT_TRUE(id.active()) << "another client";
  cycle.full = true;
  id.forget(7);
  EXPECT_FALSE(id.active());
  EXPECT_TRUE(log.has(Priority::kError, "cannot stop the identification move"));
  cycle.full = false;
  id.request(request(), 9, 3);
  id.abort("jouled is stopping");
  ASSERT_EQ(cycle.of(Command::Type::kStop).size(), 1U);
  EXPECT_THAT(replies.back().value("error", ""), HasSubstr("abandoned: jouled is stopping"));
}

}  // namespace
}  // namespace joule::daemon
