// SPDX-License-Identifier: Apache-2.0
// The move records: every field from the plan and the measurement, no NaN written as a number,
// the history read back at start (a device is never read), and a full disk reported while the
// records stay in memory and in the file's queue.
#include "joule/daemon/move_log.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace joule::daemon {
namespace {

using ::testing::HasSubstr;
using Json = nlohmann::json;

PlannedAxis planned() {
  PlannedAxis p;
  p.index = 0;
  p.name = "lift";
  p.node = 2;
  p.plan = profiles::plan_move(profiles::Kind::kTrapezoid, 2.0, 1.0);
  p.predicted.copper_j = 0.5;
  p.start_rad = 1.0;
  p.target_rad = 3.0;
  p.timing = "optimal";
  return p;
}

Event finished(std::uint32_t move) {
  Event e;
  e.type = Event::Type::kMoveFinished;
  e.move_id = move;
  e.result = MoveResult::kCompleted;
  e.measurement.copper_j = 0.51;
  e.measurement.final_position_rad = 3.0;
  e.measurement.settled = true;
  return e;
}

TEST(MoveLog, a_record_has_the_plan_and_the_measurement_and_no_nan) {
  Event e = finished(4);
  e.error_code = 0x5530;
  e.measurement.mechanical_j = std::nan("");
  const Json r = MoveLog::record(e, planned(), "another axis faulted", "t0", "t1");
  EXPECT_EQ(r["move"], 4);
  EXPECT_EQ(r["axis"], "lift");
  EXPECT_EQ(r["profile"], "trapezoid");
  EXPECT_EQ(r["predicted_copper_j"], 0.5);
  EXPECT_EQ(r["measured_copper_j"], 0.51);
  EXPECT_EQ(r["result"], "completed");
  EXPECT_EQ(r["reason"], "another axis faulted");
  EXPECT_EQ(r["emcy_code"], "0x5530");
  EXPECT_EQ(r["started_at"], "t0");
  EXPECT_THAT(r.dump(), HasSubstr("\"measured_mechanical_j\":null")) << "NaN is written as null, never as a number";
  EXPECT_FALSE(MoveLog::record(finished(5), planned(), "", "t0", "t1").contains("reason"));
}

TEST(MoveLog, a_move_of_a_drive_without_current_feedback_has_null_energy_and_the_reason) {
  Event e = finished(6);
  e.measurement.energy_measured = false;
  const Json r = MoveLog::record(e, planned(), "", "t0", "t1");
  for (const char* k : {"measured_copper_j", "measured_mechanical_j", "measured_electrical_j",
                        "measured_electrical_noregen_j", "measured_copper_j_uncertainty", "peak_current_a"})
    EXPECT_TRUE(r[k].is_null()) << k;
  EXPECT_EQ(r["measured_energy_reliable"], false);
  EXPECT_THAT(r["measured_energy_unavailable"].get<std::string>(), HasSubstr("neither current (0x6078) nor torque"));
  EXPECT_EQ(r["predicted_copper_j"], 0.5);  // the prediction stands
  EXPECT_FALSE(MoveLog::record(finished(7), planned(), "", "t0", "t1").contains("measured_energy_unavailable"));
}

// The record says when its energy is not to be relied on, and warns when the measured copper is far
// above the prediction (a servo tuned for another encoder, friction the model lacks).
TEST(MoveLog, an_uncertain_or_far_off_measurement_is_flagged_with_why) {
  Event e = finished(8);
  e.measurement.copper_uncertainty_j = 0.01;
  Json r = MoveLog::record(e, planned(), "", "t0", "t1");
  EXPECT_EQ(r["measured_energy_reliable"], true);
  EXPECT_FALSE(r.contains("measured_energy_doubt"));
  EXPECT_FALSE(r.contains("energy_warning"));
  e.measurement.copper_uncertainty_j = 0.33;  // ± 0.33 J on 0.51 J
  r = MoveLog::record(e, planned(), "", "t0", "t1");
  EXPECT_EQ(r["measured_energy_reliable"], false);
  EXPECT_THAT(r["measured_energy_doubt"].get<std::string>(), HasSubstr("comparable to the value"));
  e.measurement.copper_uncertainty_j = 0.01;
  e.measurement.feedback_faults = 3;
  r = MoveLog::record(e, planned(), "", "t0", "t1");
  EXPECT_EQ(r["measured_energy_reliable"], false);
  EXPECT_THAT(r["measured_energy_doubt"].get<std::string>(), HasSubstr("3 feedback samples were rejected"));
  e.measurement.feedback_faults = 0;
  e.measurement.copper_j = 8.0;  // 16 times the 0.5 J predicted
  r = MoveLog::record(e, planned(), "", "t0", "t1");
  EXPECT_THAT(r["energy_warning"].get<std::string>(), HasSubstr("is 16 times the prediction"));
  EXPECT_THAT(r["energy_warning"].get<std::string>(), HasSubstr("servo's tuning"));
  e.measurement.copper_j = 1.4;  // under three times: no warning
  EXPECT_FALSE(MoveLog::record(e, planned(), "", "t0", "t1").contains("energy_warning"));
}

TEST(MoveLog, records_are_appended_read_back_at_start_and_kept_to_the_history_length) {
  const std::string path = ::testing::TempDir() + "move_log_test-" + std::to_string(::getpid()) + ".jsonl";
  std::filesystem::remove(path);
  {
    MoveLog log(path);
    log.open();
    for (std::uint32_t m = 1; m <= 3; ++m)
      EXPECT_FALSE(log.append({MoveLog::record(finished(m), planned(), "", "a", "b")}));
    EXPECT_EQ(log.last(2).size(), 2U);
    EXPECT_EQ(log.last(2)[1]["move"], 3);
  }
  {
    std::ofstream(path, std::ios::app) << "not json\n[1,2]\n";  // a damaged tail is skipped
    MoveLog again(path);
    again.open();
    const Json all = again.last(100);
    ASSERT_EQ(all.size(), 3U);
    EXPECT_EQ(all[0]["move"], 1);
  }
  std::ifstream in(path);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) ++lines;
  EXPECT_EQ(lines, 5);
}

TEST(MoveLog, a_full_disk_is_reported_and_the_records_stay_in_memory_and_queued) {
  ASSERT_TRUE(std::filesystem::exists("/dev/full"));
  MoveLog log("/dev/full");
  log.open();  // a device: opened for writing, never read (it would read zeros forever)
  const std::error_code ec = log.append(
      {MoveLog::record(finished(1), planned(), "", "a", "b"), MoveLog::record(finished(1), planned(), "", "a", "b")});
  EXPECT_EQ(ec, std::errc::no_space_on_device) << ec.message();
  EXPECT_EQ(log.held(), 2U);
  EXPECT_EQ(log.last(10).size(), 2U) << "energy still answers with the records";
  EXPECT_TRUE(log.append({MoveLog::record(finished(2), planned(), "", "a", "b")}));
  EXPECT_EQ(log.held(), 3U);
}

}  // namespace
}  // namespace joule::daemon
