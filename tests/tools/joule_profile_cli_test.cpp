// SPDX-License-Identifier: Apache-2.0
// joule-profile as a user meets it: exit codes, messages naming the bad parameter, the stable
// JSON names, and the files it writes.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <sstream>

#include "subprocess.hpp"

namespace {

using nlohmann::json;
using ::testing::HasSubstr;

struct CliResult {
  int status;
  std::string output;
};

CliResult run(std::vector<std::string> args) {
  args.insert(args.begin(), JOULE_PROFILE_EXE);
  joule::testing::Subprocess p(args);
  std::string out;
  while (auto line = p.read_line(std::chrono::seconds{30})) out += *line + "\n";
  return {p.wait(std::chrono::seconds{30}), out};
}

json run_json(std::vector<std::string> args, int expected_status = 0) {
  args.push_back("--json");
  const CliResult r = run(args);
  EXPECT_EQ(r.status, expected_status) << r.output;
  return json::parse(r.output);
}

TEST(JouleProfileCli, table_flags_the_papers_errors_and_shows_the_correct_values) {
  const json t = run_json({"table"});
  int wrong = 0;
  for (const json& row : t["table2"]) {
    if (!row["m_correct_as_published"].get<bool>()) ++wrong;
    if (row["profile"] == "quadratic-spline" && row["row"] == "larger energy B") {
      EXPECT_EQ(row["published_m"], 108.0);
      EXPECT_NEAR(row["m"].get<double>(), 19.837, 5e-4);
      EXPECT_FALSE(row["m_correct_as_published"].get<bool>());
    }
  }
  EXPECT_EQ(wrong, 3);
  const CliResult text = run({"table"});
  EXPECT_EQ(text.status, 0);
  EXPECT_THAT(text.output, HasSubstr("19.8367"));
  EXPECT_THAT(text.output, HasSubstr("WRONG in the paper"));
}

TEST(JouleProfileCli, energy_reports_closed_form_and_numeric_m_and_joules) {
  const json j = run_json({"energy", "--profile", "trapezoid", "--x1", "0.25", "--theta", "3", "--duration", "1.5",
                           "--inertia", "2e-4", "--resistance", "1.1", "--torque-constant", "0.08"});
  for (const char* key : {"profile", "x1", "x2", "r2", "m", "m_numeric", "theta", "duration", "energy_j",
                          "peak_velocity", "peak_acceleration", "peak_jerk"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  const double m = 2.0 / (0.25 * 0.75 * 0.75);
  EXPECT_NEAR(j["m"].get<double>(), m, 1e-12);
  EXPECT_NEAR(j["m_numeric"].get<double>(), m, 1e-4 * m);
  EXPECT_NEAR(j["energy_j"].get<double>(), m * 1.1 * 4e-8 * 9.0 / (0.0064 * 3.375), 1e-12);
  EXPECT_TRUE(j["peak_jerk"].is_null());  // unbounded
}

TEST(JouleProfileCli, optimize_all_gives_every_kind_side_by_side) {
  const json all = run_json({"optimize", "--profile", "all", "--theta", "2", "--duration", "1"});
  ASSERT_EQ(all.size(), 6U);
  double optimal = 0;
  for (const json& r : all) {
    if (r["profile"] == "optimal") optimal = r["m"];
  }
  for (const json& r : all) EXPECT_GE(r["m"].get<double>(), optimal - 1e-12) << r["profile"];
  const json s = run_json({"optimize", "--profile", "s-curve", "--theta", "1", "--duration", "1"});
  EXPECT_NEAR(s["x2"].get<double>(), 0.32773, 5e-6);
  EXPECT_THAT(s["note"].get<std::string>(), HasSubstr("floor 0.01"));
}

TEST(JouleProfileCli, an_infeasible_move_names_the_limit_and_the_shortest_duration) {
  const json e = run_json({"optimize", "--profile", "trapezoid", "--theta", "10", "--duration", "1", "--vmax", "2"}, 2);
  EXPECT_THAT(e["error"].get<std::string>(), HasSubstr("velocity limit"));
  EXPECT_EQ(e["binding_limit"], "velocity");
  EXPECT_NEAR(e["minimum_duration"].get<double>(), 5.0, 1e-6);
  const CliResult text = run({"optimize", "--profile", "trapezoid", "--theta", "10", "--duration", "1", "--vmax", "2"});
  EXPECT_EQ(text.status, 2);
  EXPECT_THAT(text.output, HasSubstr("shortest feasible duration is 5"));
}

TEST(JouleProfileCli, bad_input_exits_nonzero_naming_the_parameter_and_its_range) {
  struct Case {
    std::vector<std::string> args;
    std::string expected;
  };
  const std::vector<Case> cases{
      {{"energy", "--profile", "trapezoid", "--x1", "0.6"}, "x1 = 0.6 is outside 0 < x1 <= 1/2"},
      {{"energy", "--profile", "s-curve", "--x1", "0.3", "--x2", "0.2"}, "0 < x1 <= x2"},
      {{"energy", "--profile", "s-curve", "--x1", "0.2", "--x2", "0.4"}, "x1 + x2 <= 1/2"},
      {{"energy", "--profile", "as-curve", "--x1", "0.1", "--x2", "0.3", "--r2", "2"}, "(x1 + x2)(1 + r2) <= 1"},
      {{"energy", "--profile", "parabolic", "--duration", "0"}, "duration = 0 s is outside 0 < duration"},
      {{"energy", "--profile", "parabolic", "--duration", "-1"}, "outside 0 < duration"},
      {{"energy", "--profile", "s-curve", "--x1", "nan", "--x2", "0.3"}, "finite"},
      {{"energy", "--profile", "parabolic", "--theta", "nan"}, "theta must be a finite"},
      {{"energy", "--profile", "wobbly"}, "unknown profile kind 'wobbly'"},
      {{"energy", "--profile", "s-curve", "--x1", "0.1"}, "s-curve needs --x2"},
      {{"optimize", "--profile", "optimal", "--vmax", "-3"}, "limit velocity = -3 must be > 0"},
      {{"optimize", "--profile", "optimal", "--inertia", "1"}, "a motor needs --inertia"},
      {{"optimize", "--profile", "optimal", "--timing", "fast"}, "unknown timing 'fast'"},
      {{"sample", "--profile", "parabolic", "--dt", "0"}, "--dt = 0 is outside 0 < dt"},
      {{"duration", "--profile", "optimal"}, "a motor needs"},
  };
  for (const Case& c : cases) {
    const CliResult r = run(c.args);
    EXPECT_EQ(r.status, 2) << c.args[0] << " " << c.expected << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr(c.expected));
    std::vector<std::string> with_json = c.args;
    with_json.push_back("--json");
    const CliResult rj = run(with_json);
    EXPECT_EQ(rj.status, 2);
    const json j = json::parse(rj.output);
    EXPECT_THAT(j["error"].get<std::string>(), HasSubstr(c.expected));
  }
}

TEST(JouleProfileCli, sample_writes_csv_from_rest_to_theta) {
  const CliResult r =
      run({"sample", "--profile", "trapezoid", "--x1", "0.25", "--theta", "2", "--duration", "1", "--dt", "0.1"});
  ASSERT_EQ(r.status, 0) << r.output;
  std::istringstream in(r.output);
  std::string line, last;
  std::getline(in, line);
  EXPECT_EQ(line, "t,position,velocity,acceleration,jerk");
  int rows = 0;
  while (std::getline(in, line)) last = line, ++rows;
  EXPECT_EQ(rows, 11);
  EXPECT_EQ(last.rfind("1,2,0,", 0), 0U) << last;  // at T: at θ, at rest
}

TEST(JouleProfileCli, plot_writes_an_svg_with_every_curve_and_its_energy) {
  const std::string file = ::testing::TempDir() + "joule_profile_plot.svg";
  const CliResult r = run({"plot", "--profile", "all", "--theta", "3", "--duration", "2", "--svg", file, "--inertia",
                           "1e-4", "--resistance", "1", "--torque-constant", "0.1"});
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream in(file);
  std::stringstream svg;
  svg << in.rdbuf();
  EXPECT_THAT(svg.str(), HasSubstr("<svg"));
  EXPECT_THAT(svg.str(), HasSubstr("velocity (rad/s)"));
  EXPECT_THAT(svg.str(), HasSubstr("time (s)"));
  for (const char* k : {"parabolic", "trapezoid", "quadratic-spline", "s-curve", "as-curve", "optimal"}) {
    EXPECT_THAT(svg.str(), HasSubstr(std::string(k) + "  M "));
  }
  EXPECT_THAT(svg.str(), HasSubstr(" J</text>"));
}

TEST(JouleProfileCli, duration_finds_the_fourth_root_optimum) {
  const json d = run_json({"duration", "--profile", "optimal", "--theta", "2", "--standby-power", "3", "--inertia",
                           "1e-3", "--resistance", "1.5", "--torque-constant", "0.2"});
  const double c = 1.5 * 1e-6 / 0.04;
  EXPECT_NEAR(d["duration"].get<double>(), std::pow(3.0 * 12.0 * c * 4.0 / 3.0, 0.25), 1e-6);
  const json capped = run_json({"duration", "--profile", "optimal", "--theta", "2", "--standby-power", "3", "--inertia",
                                "1e-3", "--resistance", "1.5", "--torque-constant", "0.2", "--deadline", "0.1"});
  EXPECT_NEAR(capped["duration"].get<double>(), 0.1, 1e-9);
  EXPECT_TRUE(capped["deadline_bound"].get<bool>());
}

}  // namespace

TEST(JouleProfileCli, from_state_plans_from_a_moving_state_or_names_the_durations_that_work) {
  const json j = run_json(
      {"from-state", "--v0", "3", "--theta", "1", "--duration", "1", "--vmax", "4", "--amax", "5", "--jmax", "50"});
  const json& segs = j["segments"];
  ASSERT_GE(segs.size(), 2U);
  EXPECT_DOUBLE_EQ(segs[0]["velocity"].get<double>(), 3.0);
  EXPECT_NEAR(j["duration"].get<double>(), 1.0, 1e-12);
  EXPECT_LE(j["peak_acceleration"].get<double>(), 5.0 * (1 + 1e-9));
  EXPECT_LE(j["peak_jerk"].get<double>(), 50.0 * (1 + 1e-9));
  // Too fast to stop at 1 rad within 0.3 s: refused, with the durations that work.
  const CliResult r = run(
      {"from-state", "--v0", "3", "--theta", "0.5", "--duration", "0.3", "--vmax", "4", "--amax", "5", "--jmax", "50"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("shortest feasible duration"), std::string::npos) << r.output;
  const CliResult bad = run({"from-state", "--v1", "9", "--vmax", "4"});
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.output.find("--v1"), std::string::npos) << bad.output;
}
