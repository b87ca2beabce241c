// SPDX-License-Identifier: Apache-2.0
// The Prometheus exposition on its own: label escaping, cumulative buckets, the latency
// histogram against its bins, the moves by result, the energy's delivered and returned parts,
// and a write that cannot happen leaving the old file alone.
#include "joule/daemon/metrics.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

namespace joule::daemon {
namespace {

double value(const std::string& text, const std::string& series) {
  const std::size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return std::nan("");
  return std::stod(text.substr(at + series.size() + 2));
}

TEST(Metrics, label_values_are_escaped_as_the_text_format_says) {
  EXPECT_EQ(prometheus_label("a\"b\\c\nd"), "a\\\"b\\\\c\\nd");
  Metrics m({"arm \"left\""}, "can0");
  const std::string text = m.render(Status{});
  EXPECT_NE(text.find("joule_heartbeat_lost_total{axis=\"arm \\\"left\\\"\"} 0"), std::string::npos) << text;
}

TEST(Metrics, error_histogram_is_cumulative_and_counts_only_completed_moves) {
  Metrics m({"a"}, "can0");
  m.count_move("a", "s-curve", "completed", 1.0, 1.003, 1.0, 0.97);  // +0.3 %, −3 %
  m.count_move("a", "s-curve", "completed", 1.0, 1.5, 1.0, 1.0);     // +50 %: only in +Inf
  m.count_move("a", "s-curve", "stopped", 1.0, 0.1, 1.0, 0.1);       // counted, not in the histogram
  m.count_move("a", "optimal", "completed", 0.0, 0.1, 0.0, 0.1);     // nothing predicted: no ratio
  const std::string t = m.render(Status{});
  EXPECT_EQ(value(t, "joule_moves_total{axis=\"a\",profile=\"s-curve\",result=\"completed\"}"), 2.0);
  EXPECT_EQ(value(t, "joule_moves_total{axis=\"a\",profile=\"s-curve\",result=\"stopped\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_moves_total{axis=\"a\",profile=\"optimal\",result=\"completed\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"copper\",le=\"0\"}"), 0.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"copper\",le=\"0.005\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"copper\",le=\"0.2\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"copper\",le=\"+Inf\"}"), 2.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_count{kind=\"copper\"}"), 2.0);
  EXPECT_NEAR(value(t, "joule_move_energy_error_ratio_sum{kind=\"copper\"}"), 0.503, 1e-12);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"electrical\",le=\"-0.05\"}"), 0.0);
  EXPECT_EQ(value(t, "joule_move_energy_error_ratio_bucket{kind=\"electrical\",le=\"-0.02\"}"), 1.0);
}

TEST(Metrics, latency_histogram_sums_the_cycles_bins_up_to_each_edge) {
  Status s;
  s.axis_count = 1;
  for (const std::int64_t ns : {5'000, 9'500, 15'000, 150'000, 1'500'000, 50'000'000}) s.stats.latency.add(ns);
  const std::string t = Metrics({"a"}, "can0").render(s);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"1e-05\"}"), 2.0) << t;
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"2e-05\"}"), 3.0);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"0.0002\"}"), 4.0);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"0.002\"}"), 5.0);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"0.02\"}"), 5.0);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_bucket{le=\"+Inf\"}"), 6.0);
  EXPECT_EQ(value(t, "joule_cycle_latency_seconds_count"), 6.0);
  EXPECT_NEAR(value(t, "joule_cycle_latency_seconds_sum"), 0.0516795, 1e-12);
}

TEST(Metrics, energy_is_split_into_delivered_and_returned_so_both_only_grow) {
  Status s;
  s.axes[0].copper_j = 1.0;
  s.axes[0].mechanical_j = -0.5;  // net: a lowered load
  s.axes[0].mechanical_returned_j = 2.0;
  s.axes[0].electrical_j = 0.5;
  s.axes[0].electrical_returned_j = 1.0;
  s.axes[0].electrical_noregen_j = 1.6;
  s.axes[0].state = drives::State::kQuickStopActive;
  const std::string t = Metrics({"lift"}, "can1").render(s);
  EXPECT_EQ(value(t, "joule_energy_joules_total{axis=\"lift\",kind=\"mechanical\"}"), 1.5);
  EXPECT_EQ(value(t, "joule_energy_returned_joules_total{axis=\"lift\",kind=\"mechanical\"}"), 2.0);
  EXPECT_EQ(value(t, "joule_energy_joules_total{axis=\"lift\",kind=\"electrical\"}"), 1.5);
  EXPECT_EQ(value(t, "joule_energy_joules_total{axis=\"lift\",kind=\"electrical_noregen\"}"), 1.6);
  EXPECT_EQ(value(t, "joule_drive_state{axis=\"lift\",state=\"quick_stop_active\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_drive_state{axis=\"lift\",state=\"operation_enabled\"}"), 0.0);
  EXPECT_EQ(value(t, "joule_bus_up{bus=\"can1\"}"), 1.0);
}

TEST(Metrics, each_bus_has_its_own_samples_in_one_family) {
  Status machine, base, arm;
  base.bus_stats.tx_frames = 10;
  arm.bus_stats.tx_frames = 20;
  arm.bus_stats.bus_off = 1;
  arm.bus = BusState::kBusOff;
  const std::string t =
      Metrics({"left", "shoulder"}, std::vector<std::string>{"can0", "can1"}).render(machine, {&base, &arm});
  EXPECT_EQ(value(t, "joule_bus_up{bus=\"can0\"}"), 1.0) << t;
  EXPECT_EQ(value(t, "joule_bus_up{bus=\"can1\"}"), 0.0);
  EXPECT_EQ(value(t, "joule_bus_frames_total{bus=\"can1\",direction=\"tx\"}"), 20.0);
  EXPECT_EQ(value(t, "joule_bus_errors_total{bus=\"can1\",kind=\"bus_off\"}"), 1.0);
  EXPECT_EQ(value(t, "joule_bus_errors_total{bus=\"can0\",kind=\"bus_off\"}"), 0.0);
  // The text format wants a family's samples together, after its one TYPE line.
  EXPECT_EQ(t.find("# TYPE joule_bus_up"), t.rfind("# TYPE joule_bus_up"));
  EXPECT_LT(t.find("joule_bus_up{bus=\"can1\"}"), t.find("# TYPE", t.find("# TYPE joule_bus_up") + 1));
}

TEST(Metrics, a_write_that_fails_reports_it_and_leaves_the_old_file) {
  const std::string dir = ::testing::TempDir() + "metrics-test-" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const Metrics m({"a"}, "can0");
  ASSERT_FALSE(m.write(dir + "/joule.prom", Status{}));
  std::ifstream in(dir + "/joule.prom");
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), m.render(Status{}));
  EXPECT_FALSE(std::filesystem::exists(dir + "/joule.prom.tmp"));
  const std::error_code ec = m.write(dir + "/missing/joule.prom", Status{});
  EXPECT_EQ(ec, std::errc::no_such_file_or_directory) << ec.message();
}

// The Grafana dashboard asks only for series jouled writes: every joule_* name in its queries is a
// family (or a histogram's _bucket) of the exposition.
TEST(Metrics, the_grafana_dashboard_queries_only_metrics_jouled_writes) {
  std::ifstream in(JOULE_SOURCE_DIR "/contrib/grafana-joule.json");
  ASSERT_TRUE(in) << "contrib/grafana-joule.json";
  const nlohmann::json dash = nlohmann::json::parse(in);
  Metrics m({"a"}, "can0");
  m.count_move("a", "optimal", "completed", 1.0, 1.0, 1.0, 1.0);
  const std::string text = m.render(Status{});
  std::set<std::string> written;
  const std::regex sample(R"((?:^|\n)(joule_[a-z_]+)[{ ])");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), sample); it != std::sregex_iterator(); ++it)
    written.insert((*it)[1]);
  int queries = 0;
  const std::regex name(R"(joule_[a-z_]+)");
  for (const auto& panel : dash.at("panels")) {
    for (const auto& target : panel.at("targets")) {
      const std::string expr = target.at("expr");
      ++queries;
      for (auto it = std::sregex_iterator(expr.begin(), expr.end(), name); it != std::sregex_iterator(); ++it)
        EXPECT_TRUE(written.count(it->str())) << it->str() << " in " << expr;
      // A fleet: every series chosen by the job and instance variables, every sum kept per robot.
      const std::regex selector(R"(joule_[a-z_]+(\{[^}]*\})?)");
      for (auto it = std::sregex_iterator(expr.begin(), expr.end(), selector); it != std::sregex_iterator(); ++it)
        EXPECT_THAT(it->str(), ::testing::HasSubstr(R"(job=~"$job",instance=~"$instance")")) << expr;
      const std::regex by(R"(by \(([^)]*)\))");
      for (auto it = std::sregex_iterator(expr.begin(), expr.end(), by); it != std::sregex_iterator(); ++it)
        EXPECT_THAT((*it)[1].str(), ::testing::HasSubstr("instance")) << expr;
    }
  }
  EXPECT_GE(queries, 8);
  std::set<std::string> variables;
  for (const auto& v : dash.at("templating").at("list")) variables.insert(v.at("name").get<std::string>());
  EXPECT_TRUE(variables.count("job") && variables.count("instance") && variables.count("axis"));
}

}  // namespace
}  // namespace joule::daemon
