// SPDX-License-Identifier: Apache-2.0
// What jouled writes down, on its own in a temporary directory: the log directory made and
// moves.jsonl opened; a metrics textfile whose directory is missing stops the start with its path;
// the textfile at most once a metrics.period unless forced; SIGHUP's reopen after logrotate moved
// the file; the cycle's news reported and counted, the work left to the daemon.
#include "joule/daemon/records.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "read_file.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
namespace fs = std::filesystem;
using joule::testing::read_file;

struct RecordsTest : ::testing::Test {
  std::string root = ::testing::TempDir() + "records_" + std::to_string(::getpid()) + "_" +
                     ::testing::UnitTest::GetInstance()->current_test_info()->name();
  config::Config config;
  std::vector<nlohmann::json> broadcast;
  void SetUp() override {
    fs::remove_all(root);
    config.log.directory = root + "/log/jouled";  // not there yet
    config.buses.resize(1);
    config.buses[0].interface = "can0";
    config.axes.resize(1);
    config.axes[0].name = "lift";
    config.axes[0].node = 2;
    config.metrics.period = 1s;
  }
  void TearDown() override { fs::remove_all(root); }
  Status one_axis() const {
    Status s;
    s.axis_count = 1;
    return s;
  }
};

TEST_F(RecordsTest, open_makes_the_directory_and_a_missing_metrics_directory_is_named) {
  {
    Records r(config, [this](const nlohmann::json& e) { broadcast.push_back(e); });
    r.open();
    EXPECT_TRUE(fs::is_regular_file(config.log.directory + "/moves.jsonl"));
    r.close();
  }
  config.metrics.textfile = root + "/no/such/dir/joule.prom";
  Records r(config, [](const nlohmann::json&) {});
  try {
    r.open();
    FAIL() << "a metrics directory that is not there must stop the start";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr(root + "/no/such/dir"));
    EXPECT_THAT(e.what(), HasSubstr("No such file or directory"));
  }
}

TEST_F(RecordsTest, the_metrics_textfile_is_written_once_a_period_unless_forced) {
  config.metrics.textfile = root + "/joule.prom";
  fs::create_directories(root);
  Records r(config, [](const nlohmann::json&) {});
  r.open();
  const Records::Clock::time_point t0{100s};
  const Status s = one_axis();
  r.write_metrics(s, {}, t0, false);
  ASSERT_TRUE(fs::exists(config.metrics.textfile));
  EXPECT_THAT(read_file(config.metrics.textfile), HasSubstr("joule_"));
  fs::remove(config.metrics.textfile);
  r.write_metrics(s, {}, t0 + 500ms, false);
  EXPECT_FALSE(fs::exists(config.metrics.textfile)) << "not before metrics.period has passed";
  r.write_metrics(s, {}, t0 + 1s, false);
  EXPECT_TRUE(fs::exists(config.metrics.textfile));
  fs::remove(config.metrics.textfile);
  r.write_metrics(s, {}, t0 + 1100ms, true);
  EXPECT_TRUE(fs::exists(config.metrics.textfile)) << "the final counts are written whenever asked";
  r.close();
}

TEST_F(RecordsTest, reopen_after_logrotate_writes_a_new_file_and_news_is_reported) {
  Records r(config, [this](const nlohmann::json& e) { broadcast.push_back(e); });
  r.open();
  const std::string moves = config.log.directory + "/moves.jsonl";
  fs::rename(moves, moves + ".1");
  r.reopen();
  ASSERT_FALSE(r.moves().append({nlohmann::json{{"axis", "lift"}, {"result", "completed"}}}));
  EXPECT_THAT(read_file(moves), HasSubstr("\"completed\""));
  EXPECT_EQ(read_file(moves + ".1"), "");

  Event lost;
  lost.type = Event::Type::kHeartbeatLost;
  lost.axis = 0;
  EXPECT_TRUE(r.report(lost));
  ASSERT_EQ(broadcast.size(), 1U);
  EXPECT_EQ(broadcast[0].value("event", ""), "heartbeat-lost");
  EXPECT_THAT(r.metrics().render(one_axis()), HasSubstr("joule_heartbeat_lost_total{axis=\"lift\"} 1"));
  Event finished;
  finished.type = Event::Type::kMoveFinished;
  EXPECT_FALSE(r.report(finished)) << "a move's end is the tracker's, routed by the daemon";
  EXPECT_EQ(broadcast.size(), 1U);
  r.close();
}

}  // namespace
}  // namespace joule::daemon
