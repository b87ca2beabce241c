// SPDX-License-Identifier: Apache-2.0
// jouled without CAN (bus.interface: sim), end to end and natively: the daemon loads the
// simulation module, brings two simulated drives to Operation Enabled over the same CANopen it
// speaks on a real bus, moves them, logs the energy, answers status and stops on SIGTERM. The
// simulated drives' own integrals (0x2000, read through jouled's sdo-read) are the truth.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <linux/can.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <string>

#include "control_client.hpp"
#include "eds_without.hpp"
#include "read_file.hpp"
#include "seed.hpp"
#include "subprocess.hpp"

namespace joule {
namespace {

using namespace std::chrono_literals;
using ::testing::AnyOf;
using testing::Control;
using ::testing::HasSubstr;
using testing::Json;
using testing::read_file;
using testing::Subprocess;

class JouledSim : public ::testing::Test {
 protected:
  std::string dir;
  std::unique_ptr<Subprocess> daemon;
  std::unique_ptr<Control> control;
  std::string extra_yaml;    // more top-level keys for joule.yaml
  std::string lift_yaml;     // more keys for the axis lift (four spaces in)
  std::string axes_yaml;     // more keys for both axes (four spaces in)
  std::string command;       // how jouled is started (sh), when not the usual way
  bool ready_in_log = true;  // wait for "ready:" on jouled's stderr
  // Two simulated buses (buses:): lift on "base" (SYNC every 2 ms), turn on "arm" (every 4 ms),
  // both node 2.
  bool two_buses = false;
  std::string encoder = "1048576";  // increments per turn of both axes' encoders
  std::string limits_extra;         // more limits of both axes (", key: value")
  std::string lift_mode = "csp", turn_mode = "csv";
  std::string feedback = "    feedback: {current_mean: \"0x2010:00\", current_delay_us: 31.25}\n";
  std::string eds;  // both axes' EDS (and so their simulated drives')

  void SetUp() override {
    dir = ::testing::TempDir() + "jouled-sim-" + std::to_string(::getpid());
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
  }
  void TearDown() override {
    control.reset();
    if (daemon) {
      daemon->signal(SIGTERM);
      EXPECT_EQ(daemon->wait(15s), 0) << output();
    }
  }
  void start(const std::string& bus_extra = "",
             const std::string& motor = "inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0") {
    if (two_buses) {
      std::ofstream(dir + "/joule.yaml") << "buses:\n  - {name: base, interface: sim, sync_period_ms: 2" << bus_extra
                                         << "}\n  - {name: arm, interface: sim, sync_period_ms: 4" << bus_extra
                                         << "}\naxes:\n";
    } else {
      std::ofstream(dir + "/joule.yaml") << "bus: {interface: sim, sync_period_ms: 2" << bus_extra << "}\n"
                                         << "axes:\n";
    }
    for (const char* name : {"lift", "turn"}) {
      const bool lift = name[0] == 'l';
      std::ofstream(dir + "/joule.yaml", std::ios::app)
          << "  - name: " << name << (two_buses ? lift ? "\n    bus: base" : "\n    bus: arm" : "")
          << "\n    node: " << (lift || two_buses ? 2 : 3) << "\n    mode: " << (lift ? lift_mode : turn_mode)
          << "\n    encoder_increments: " << encoder << "\n"
          << "    motor: {" << motor << "}\n"
          << "    limits: {velocity: 200, acceleration: 4000, current: 9" << limits_extra << "}\n"
          << feedback << (eds.empty() ? std::string() : "    eds: " + eds + "\n") << (name[0] == 'l' ? lift_yaml : "")
          << axes_yaml;
    }
    std::ofstream(dir + "/joule.yaml", std::ios::app)
        << "control: {socket: " << dir << "/jouled.sock, mode: \"0660\", group: root}\n"
        << "log: {directory: " << dir << "/log" << (getenv("JOULE_SIM_TRACE") ? ", trace_candump: true" : "") << "}\n"
        << "realtime: {priority: 50}\n"
        << extra_yaml;
    if (command.empty())
      command = std::string("exec ") + JOULED_EXE + " --config " + dir + "/joule.yaml 2>" + dir + "/jouled.log";
    daemon = std::make_unique<Subprocess>(std::vector<std::string>{"sh", "-c", command});
    for (int i = 0; i < 200 && !std::filesystem::exists(dir + "/jouled.sock"); ++i) std::this_thread::sleep_for(50ms);
    for (int i = 0; ready_in_log && i < 300 && output().find("ready:") == std::string::npos &&
                    output().find("error") == std::string::npos;
         ++i) {
      std::this_thread::sleep_for(50ms);
    }
    if (ready_in_log) {
      ASSERT_THAT(output(), HasSubstr("ready:"));
    }
    control = std::make_unique<Control>(dir + "/jouled.sock");
    ASSERT_TRUE(control->connected());
  }
  std::string output() { return read_file(dir + "/jouled.log"); }
  // How close a record's measured copper must be to the truth: 1 %, or where jouled says the
  // measurement is doubtful (samples rejected or lost on a starved machine) its own bound.
  static double copper_tolerance(const Json& record, double truth_j) {
    const double one_percent = 0.01 * truth_j;
    if (record.value("measured_energy_reliable", true)) return one_percent;
    return std::max(one_percent, record.value("measured_copper_j_uncertainty", 0.0));
  }
  // The simulated drive's truth: 0x2000 since power-on, 0x2003 the last move alone.
  double truth(unsigned node, unsigned sub, const std::string& bus = "", const char* index = "0x2000") {
    Json r = {{"cmd", "sdo-read"}, {"node", node}, {"index", index}, {"sub", sub}, {"type", "f64"}};
    if (!bus.empty()) r["bus"] = bus;
    const Json a = control->call(r);
    EXPECT_TRUE(a.value("ok", false)) << a.dump();
    return std::stod(a.value("value", "nan"));
  }
};

TEST_F(JouledSim, moves_two_simulated_drives_and_measures_their_energy_against_the_simulations_truth) {
  ASSERT_NO_FATAL_FAILURE(start());
  EXPECT_THAT(output(), HasSubstr("2 simulated joule-vdrive drive(s), node 2, 3"));
  const Json st = control->call({{"cmd", "status"}});
  EXPECT_EQ(st["interface"], "sim");
  EXPECT_EQ(st["sync"]["source"], "user space");
  ASSERT_EQ(st["axes"].size(), 2U);
  for (const auto& a : st["axes"]) EXPECT_EQ(a["state"], "Operation enabled") << a.dump();
  const double before_lift = truth(2, 1), before_turn = truth(3, 1);
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 8.0}, {"turn", -5.0}}}, {"duration", 0.4}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  ASSERT_EQ(m["records"].size(), 2U);
  const double true_lift = truth(2, 1) - before_lift, true_turn = truth(3, 1) - before_turn;
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    const double truth_j = r["axis"] == "lift" ? true_lift : true_turn;
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), truth_j, 0.01 * truth_j) << r.dump();
  }
  EXPECT_NEAR(m["records"][0]["final_position_rad"].get<double>(), m["records"][0]["axis"] == "lift" ? 8.0 : -5.0,
              2e-3);
  const Json after = control->call({{"cmd", "status"}});
  EXPECT_GT(after["stats"]["latency"]["samples"].get<double>(), 100.0) << after.dump();
}

// Drives in Profile Position (mode pp): jouled plans the energy-optimal trapezoid, writes it to
// each drive's generator (0x6081, 0x6083, 0x6084) and starts both with the new-set-point
// handshake in one cycle. The drives take the planned duration, and the copper is the
// trapezoid's M = 13.5 (the paper's), against the optimum's 12, measured against the truth.
TEST_F(JouledSim, profile_position_drives_run_the_energy_optimal_trapezoid_in_the_planned_time) {
  lift_mode = turn_mode = "pp";
  ASSERT_NO_FATAL_FAILURE(start());
  const double theta[2] = {8.0, -5.0}, T = 0.6, period = 0.002;
  const double before[2] = {truth(2, 1), truth(3, 1)};
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", theta[0]}, {"turn", theta[1]}}}, {"duration", T}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  ASSERT_EQ(m["records"].size(), 2U);
  for (const auto& r : m["records"]) {
    const int k = r["axis"] == "lift" ? 0 : 1;
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_EQ(r["profile"], "trapezoid") << r.dump();
    const double true_j = truth(2U + static_cast<unsigned>(k), 1) - before[k];
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), true_j, copper_tolerance(r, true_j)) << r.dump();
    // The generator's trapezoid, rounded to the drive's integers, ends in the planned duration;
    // the drive reports its target reached once its servo has settled there, a few periods on.
    EXPECT_NEAR(r["drive_profile"]["duration_s"].get<double>(), T, 1e-6) << r.dump();
    ASSERT_TRUE(r["drive_duration_s"].is_number()) << r.dump();
    EXPECT_GE(r["drive_duration_s"].get<double>(), T - period) << r.dump();
    EXPECT_LE(r["drive_duration_s"].get<double>(), T + 4 * period) << r.dump();
    // M = copper T³ / (r (J/K)² θ²): 13.5 for the trapezoid with a third of the time accelerating.
    const double scale = 1.0 * 1e-6 * theta[k] * theta[k] / (T * T * T);
    std::printf("%s: M measured %.4f, true %.4f, predicted %.4f; the drive took %.4f s of %.4f\n",
                r["axis"].get<std::string>().c_str(), r["measured_copper_j"].get<double>() / scale, true_j / scale,
                r["predicted_copper_j"].get<double>() / scale, r["drive_duration_s"].get<double>(), T);
    EXPECT_NEAR(r["predicted_copper_j"].get<double>() / scale, 13.5, 1e-6) << r.dump();
    EXPECT_NEAR(true_j / scale, 13.5, 0.135) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), theta[k], 2e-3) << r.dump();
  }
  // What the drive cannot run is refused with why.
  const Json s =
      control->call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", T}, {"profile", "optimal"}});
  EXPECT_FALSE(s.value("ok", true));
  EXPECT_THAT(s.value("error", ""), HasSubstr("runs in mode pp"));
  const Json j = control->call({{"cmd", "velocity"}, {"velocities", {{"lift", 1.0}}}});
  EXPECT_FALSE(j.value("ok", true)) << j.dump();
  EXPECT_THAT(j.value("error", ""), HasSubstr("mode pp"));
}

// The drive issue 30 names, simulated from its vendor's EDS: PP and homing only, its PDO mappings
// fixed (RPDO3 controlword + target, TPDO3 statusword + position), no current feedback. jouled uses
// its own PDOs as they are; the move ends in its planned time, its energy unmeasured and said so.
TEST_F(JouledSim, a_pp_only_drive_with_fixed_pdos_from_its_eds_moves_through_its_own_pdos) {
  lift_mode = turn_mode = "pp";
  feedback = "";
  eds = JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds";
  ASSERT_NO_FATAL_FAILURE(start());
  const Json st = control->call({{"cmd", "status"}});
  for (const auto& a : st["axes"]) EXPECT_EQ(a["state"], "Operation enabled") << a.dump();
  const double before = truth(2, 1);
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 4.0}, {"turn", -2.0}}}, {"duration", 0.5}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_TRUE(r["measured_copper_j"].is_null()) << r.dump();
    EXPECT_THAT(r.value("measured_energy_unavailable", ""), HasSubstr("neither current")) << r.dump();
    ASSERT_TRUE(r["drive_duration_s"].is_number()) << r.dump();
    EXPECT_GE(r["drive_duration_s"].get<double>(), 0.5 - 0.002) << r.dump();
    EXPECT_LE(r["drive_duration_s"].get<double>(), 0.5 + 0.008) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), r["axis"] == "lift" ? 4.0 : -2.0, 2e-3) << r.dump();
  }
  // The drive's truth all the same: the trapezoid's M = 13.5.
  const double scale = 1.0 * 1e-6 * 16.0 / 0.125;
  EXPECT_NEAR((truth(2, 1) - before) / scale, 13.5, 0.135);
  // jouled mapped nothing: the drive's fixed RPDO3 carries the target (0x400 + node).
  const Json mapping =
      control->call({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x1602"}, {"sub", 2}, {"type", "u32"}});
  EXPECT_THAT(mapping.value("value", ""), HasSubstr("(0x607A0020)")) << mapping.dump();
}

// The same actuator with its RPDO3 gone: its one fixed RPDO carries the controlword alone. The
// target goes by SDO with the trapezoid before each move, a stop is Halt (bit 8) at the move's
// deceleration, and the next move's set-point takes the halt off.
TEST_F(JouledSim, a_pp_drive_whose_pdos_cannot_carry_the_target_gets_it_by_sdo_and_halts_on_a_stop) {
  lift_mode = turn_mode = "pp";
  feedback = "";
  eds = testing::eds_without(JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds", dir + "/cw_only.eds", {"1402", "1602"});
  ASSERT_NO_FATAL_FAILURE(start());
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 3.0}, {"turn", -1.5}}}, {"duration", 0.4}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_TRUE(r["drive_profile"]["target_position"].is_number()) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), r["axis"] == "lift" ? 3.0 : -1.5, 2e-3) << r.dump();
  }
  // A long move, stopped in its middle: the drive halts short of its target and stays there.
  const Json go = control->call({{"cmd", "move"}, {"targets", {{"lift", 13.0}}}, {"duration", 2.0}});
  ASSERT_TRUE(go.value("ok", false)) << go.dump();
  for (int i = 0; i < 200; ++i) {
    const Json st = control->call({{"cmd", "status"}});
    if (st["axes"][0]["position_rad"].get<double>() > 6.0) break;
    std::this_thread::sleep_for(10ms);
  }
  EXPECT_TRUE(control->call({{"cmd", "stop"}, {"axes", {"lift"}}, {"wait", true}}, 10s).value("ok", false));
  std::this_thread::sleep_for(300ms);
  const Json after = control->call({{"cmd", "status"}});
  const double rest = after["axes"][0]["position_rad"].get<double>();
  EXPECT_GT(rest, 6.0);
  EXPECT_LT(rest, 12.5);
  std::this_thread::sleep_for(300ms);
  EXPECT_NEAR(control->call({{"cmd", "status"}})["axes"][0]["position_rad"].get<double>(), rest, 2e-3)
      << "a halted drive went on";
  const Json log = control->call({{"cmd", "energy"}, {"last", 1}});
  EXPECT_EQ(log["moves"][0]["result"], "stopped") << log.dump();
  // The next move: its set-point takes the halt off.
  const Json back =
      control->call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.0}, {"wait", true}}, 20s);
  ASSERT_TRUE(back.value("ok", false)) << back.dump();
  EXPECT_NEAR(back["records"][0]["final_position_rad"].get<double>(), 0.0, 2e-3) << back.dump();
}

// The paper's point on the emulator: a PP drive's energy-optimal trapezoid against the optimum
// a CSP drive streams, the same move on the same motor: 13.5 / 12 of its copper.
TEST_F(JouledSim, the_trapezoid_of_a_pp_drive_costs_an_eighth_more_than_the_optimum_streamed_in_csp) {
  lift_mode = "pp";
  turn_mode = "csp";
  ASSERT_NO_FATAL_FAILURE(start());
  const double before[2] = {truth(2, 1), truth(3, 1)};
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 6.0}, {"turn", 6.0}}}, {"duration", 0.5}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  double true_j[2] = {0, 0};
  for (const auto& r : m["records"]) {
    const int k = r["axis"] == "lift" ? 0 : 1;
    EXPECT_EQ(r["profile"], k == 0 ? "trapezoid" : "optimal") << r.dump();
    true_j[k] = truth(2U + static_cast<unsigned>(k), 1) - before[k];
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), true_j[k], copper_tolerance(r, true_j[k])) << r.dump();
  }
  std::printf("copper: trapezoid (pp) %.5f J, optimal (csp) %.5f J, ratio %.4f (13.5/12 = 1.125)\n", true_j[0],
              true_j[1], true_j[0] / true_j[1]);
  EXPECT_NEAR(true_j[0] / true_j[1], 13.5 / 12.0, 0.01);
}

// An S-curve through a PP drive's jerk-limited ramp (0x6086 = 3, profile jerk 0x60A4): the same
// S-curve as a CSP drive streams, on the same motor, costs the same copper; it ends in its planned
// time; a stop rests where the drive's brake (its deceleration and jerk) does; a trapezoid after
// it puts the linear ramp back.
TEST_F(JouledSim, an_s_curve_on_a_pp_drives_jerk_limited_ramp_costs_what_the_streamed_s_curve_does) {
  lift_mode = "pp";
  turn_mode = "csp";
  ASSERT_NO_FATAL_FAILURE(start());
  const double T = 0.5;
  const double before[2] = {truth(2, 1), truth(3, 1)};
  const Json m = control->call({{"cmd", "move"},
                                {"targets", {{"lift", 6.0}, {"turn", 6.0}}},
                                {"duration", T},
                                {"profile", "s-curve"},
                                {"wait", true}},
                               20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  double true_j[2] = {0, 0};
  for (const auto& r : m["records"]) {
    const int k = r["axis"] == "lift" ? 0 : 1;
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_EQ(r["profile"], "s-curve") << r.dump();
    true_j[k] = truth(2U + static_cast<unsigned>(k), 1) - before[k];
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), true_j[k], copper_tolerance(r, true_j[k])) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), 6.0, 2e-3) << r.dump();
    if (k == 0) {
      ASSERT_TRUE(r["drive_profile"]["profile_jerk"].is_number()) << r.dump();
      EXPECT_NEAR(r["drive_profile"]["duration_s"].get<double>(), T, 1e-6) << r.dump();
      EXPECT_GE(r["drive_duration_s"].get<double>(), T - 0.002) << r.dump();
      EXPECT_LE(r["drive_duration_s"].get<double>(), T + 0.008) << r.dump();
    }
  }
  const double scale = 1.0 * 1e-6 * 36.0 / (T * T * T);
  std::printf("s-curve copper: pp %.5f J (M %.3f), csp %.5f J (M %.3f), ratio %.4f\n", true_j[0], true_j[0] / scale,
              true_j[1], true_j[1] / scale, true_j[0] / true_j[1]);
  EXPECT_NEAR(true_j[0] / true_j[1], 1.0, 0.01);
  const Json type = control->call({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x6086"}, {"type", "i16"}});
  EXPECT_EQ(type.value("value", ""), "3") << type.dump();

  // Stopped in the middle of a long S-curve: the drive brakes to rest at its own deceleration and
  // jerk, where jouled's reference rests too (the record's final position), and stays there.
  const Json go =
      control->call({{"cmd", "move"}, {"targets", {{"lift", 20.0}}}, {"duration", 2.0}, {"profile", "s-curve"}});
  ASSERT_TRUE(go.value("ok", false)) << go.dump();
  for (int i = 0; i < 200; ++i) {
    if (control->call({{"cmd", "status"}})["axes"][0]["position_rad"].get<double>() > 10.0) break;
    std::this_thread::sleep_for(10ms);
  }
  const Json stop = control->call({{"cmd", "stop"}, {"axes", {"lift"}}, {"wait", true}}, 10s);
  ASSERT_TRUE(stop.value("ok", false)) << stop.dump();
  std::this_thread::sleep_for(300ms);
  const Json log = control->call({{"cmd", "energy"}, {"last", 1}});
  EXPECT_EQ(log["moves"][0]["result"], "stopped") << log.dump();
  const double rest = control->call({{"cmd", "status"}})["axes"][0]["position_rad"].get<double>();
  EXPECT_GT(rest, 10.0);
  EXPECT_LT(rest, 19.0);
  EXPECT_NEAR(log["moves"][0]["final_position_rad"].get<double>(), rest, 2e-3) << log.dump();
  EXPECT_EQ(control->call({{"cmd", "status"}})["axes"][0]["state"], "Operation enabled");

  // A trapezoid next: the linear ramp again.
  const Json back = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.5}, {"profile", "trapezoid"}, {"wait", true}},
      20s);
  ASSERT_TRUE(back.value("ok", false)) << back.dump();
  EXPECT_NEAR(back["records"][0]["final_position_rad"].get<double>(), 0.0, 2e-3) << back.dump();
  const Json linear = control->call({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x6086"}, {"type", "i16"}});
  EXPECT_EQ(linear.value("value", ""), "0") << linear.dump();
}

// The battery objective through jouled (issue 29): a machine whose drives regenerate nothing
// (a brake resistor: regen_efficiency 0) plans for the battery; each record names the objective
// and logs the predicted and measured battery energy, both against the drive's battery truth
// (0x2005, given the same efficiencies); the battery-timed trapezoid costs less there than the
// copper-timed one.
TEST_F(JouledSim, a_battery_machine_logs_its_predicted_and_measured_supply_energy_against_the_truth) {
  extra_yaml = "energy: {objective: battery, regen_efficiency: 0, motoring_efficiency: 0.9}\n";
  ASSERT_NO_FATAL_FAILURE(start());
  auto write_real = [&](unsigned sub, const char* value) {
    const Json w = control->call(
        {{"cmd", "sdo-write"}, {"node", 2}, {"index", "0x2005"}, {"sub", sub}, {"type", "f64"}, {"value", value}});
    ASSERT_TRUE(w.value("ok", false)) << w.dump();
  };
  ASSERT_NO_FATAL_FAILURE(write_real(1, "0"));
  ASSERT_NO_FATAL_FAILURE(write_real(2, "0.9"));
  double battery_timed = 0.0;
  for (const char* kind : {"optimal", "trapezoid"}) {
    const double before = truth(2, 3, "", "0x2005");
    const Json m = control->call(
        {{"cmd", "move"}, {"targets", {{"lift", 12.0}}}, {"duration", 0.4}, {"profile", kind}, {"wait", true}}, 20s);
    ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
    const Json& r = m["records"][0];
    const double true_j = truth(2, 3, "", "0x2005") - before;
    EXPECT_EQ(r["objective"], "battery") << r.dump();
    EXPECT_THAT(r.value("note", ""), HasSubstr("objective battery")) << r.dump();
    std::printf("%s: battery %.5f J true, %.5f predicted, %.5f measured\n", kind, true_j,
                r["predicted_battery_j"].get<double>(), r["measured_battery_j"].get<double>());
    EXPECT_NEAR(r["measured_battery_j"].get<double>(), true_j, 0.01 * true_j) << r.dump();
    // Within 1 % where the shape is smooth (optimal's friction family); the kinds' families the
    // battery may choose step or turn their acceleration, and its own shape brakes where the power
    // is about zero: the drive's servo overshoots, which a battery without regeneration pays for.
    const bool smooth = r["profile"] == "optimal" && r.value("note", "").find("the battery's own") == std::string::npos;
    const double tolerance = smooth ? 0.01 : 0.08;
    EXPECT_NEAR(r["predicted_battery_j"].get<double>(), true_j, tolerance * true_j) << r.dump();
    if (std::string(kind) == "trapezoid") battery_timed = true_j;
    ASSERT_TRUE(control->call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.0}, {"wait", true}}, 20s)
                    .value("ok", false));
  }
  // The same trapezoid at the copper's timing (the paper's third accelerating) costs the battery more.
  const double before = truth(2, 3, "", "0x2005");
  const Json m = control->call({{"cmd", "move"},
                                {"targets", {{"lift", 12.0}}},
                                {"duration", 0.4},
                                {"profile", "trapezoid"},
                                {"timing", "paper"},
                                {"wait", true}},
                               20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  const double copper_timed = truth(2, 3, "", "0x2005") - before;
  std::printf("trapezoid: battery %.5f J at the battery's timing, %.5f J at a third accelerating (%.1f %% less)\n",
              battery_timed, copper_timed, (1 - battery_timed / copper_timed) * 100);
  EXPECT_LT(battery_timed, copper_timed);
}

// Two axes on one DC bus: the supply's energy, from their summed measured power, against
// joule-vdrive's DC link (0x2006: both drives on one modelled link, summed each servo step), and
// the plans' prediction. Without regeneration (a brake resistor), a move of turn started while
// lift brakes takes lift's braking energy: the supply pays less than two supplies would. The
// planner's staggered starts (stagger: true) are searched and not taken: shortening a move to
// make room costs more than the braking it would share.
TEST_F(JouledSim, axes_on_one_dc_bus_share_braking_and_record_the_supplys_energy_against_its_truth) {
  extra_yaml =
      "energy: {objective: battery, motoring_efficiency: 0.9}\n"
      "dc_buses:\n  - {name: battery, brake_resistor: true, stagger: true}\n";
  axes_yaml = "    dc_bus: battery\n";
  ASSERT_NO_FATAL_FAILURE(start());
  const Json st = control->call({{"cmd", "status"}});
  ASSERT_TRUE(st.contains("dc_buses")) << st.dump();
  EXPECT_EQ(st["dc_buses"][0]["name"], "battery");
  const Json members =
      control->call({{"cmd", "sdo-read"}, {"node", 3}, {"index", "0x2006"}, {"sub", 8}, {"type", "u8"}});
  EXPECT_EQ(members.value("hex", ""), "02") << members.dump();
  // The supply's record of the busy period that holds `move`.
  auto record_of = [&](const Json& move) { return testing::dc_bus_record_of(*control, move); };

  // Both at once (the planner searched staggered starts and kept them together).
  double before = truth(2, 4, "", "0x2006");
  const Json both = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 12.0}, {"turn", -12.0}}}, {"duration", 0.6}, {"wait", true}}, 20s);
  ASSERT_TRUE(both.value("ok", false)) << both.dump() << output();
  Json rec = record_of(both["move"]);
  ASSERT_FALSE(rec.is_null()) << output();
  std::this_thread::sleep_for(100ms);
  double true_j = truth(2, 4, "", "0x2006") - before;
  // Read a moment apart: the link settles the holding servos' steps in between.
  EXPECT_NEAR(truth(3, 4, "", "0x2006") - before, true_j, 1e-3 * true_j) << "both drives are on the one link";
  EXPECT_EQ(rec["staggered"], false) << rec.dump();
  EXPECT_EQ(rec["brake_resistor"], true);
  std::printf("together: supply %.5f J true, %.5f measured, %.5f predicted (burnt %.5f J)\n", true_j,
              rec["measured_battery_j"].get<double>(), rec["predicted_battery_j"].get<double>(),
              rec["measured_burnt_j"].get<double>());
  EXPECT_NEAR(rec["measured_battery_j"].get<double>(), true_j, 0.01 * true_j) << rec.dump();
  EXPECT_NEAR(rec["predicted_battery_j"].get<double>(), true_j, 0.01 * true_j) << rec.dump();

  // turn starts as lift brakes (the paper's symmetric s-curves): one busy period, two moves.
  before = truth(2, 4, "", "0x2006");
  const Json first = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 0.6}, {"profile", "s-curve"}, {"timing", "paper"}});
  ASSERT_TRUE(first.value("ok", false)) << first.dump();
  std::this_thread::sleep_for(300ms);
  const Json second = control->call({{"cmd", "move"},
                                     {"targets", {{"turn", 0.0}}},
                                     {"duration", 0.6},
                                     {"profile", "s-curve"},
                                     {"timing", "paper"},
                                     {"wait", true}},
                                    20s);
  ASSERT_TRUE(second.value("ok", false)) << second.dump();
  rec = record_of(second["move"]);
  ASSERT_FALSE(rec.is_null()) << output();
  std::this_thread::sleep_for(100ms);
  true_j = truth(2, 4, "", "0x2006") - before;
  ASSERT_EQ(rec["moves"].size(), 2U) << rec.dump();
  // What two supplies of their own would have paid: each axis's battery energy, measured.
  double separate = 0.0;
  const Json e = control->call({{"cmd", "energy"}, {"last", 2}});
  for (const Json& r : e["moves"]) separate += r["measured_battery_j"].get<double>();
  std::printf(
      "turn while lift brakes: supply %.5f J true, %.5f measured; %.5f J on supplies of their own (%.1f %% "
      "more)\n",
      true_j, rec["measured_battery_j"].get<double>(), separate, (separate / true_j - 1) * 100);
  EXPECT_NEAR(rec["measured_battery_j"].get<double>(), true_j, 0.01 * true_j) << rec.dump();
  EXPECT_GT(separate, 1.05 * true_j) << "lift's braking fed turn's acceleration";
  EXPECT_THAT(read_file(dir + "/log/moves.jsonl"), HasSubstr("\"record\":\"dc_bus\""));
}

// One supply for two CAN buses of different periods (2 and 4 ms): each simulated bus's drive on
// the one DC link of jouled's process; jouled sums the axes' energies per period of the first
// bus. turn's move started as lift brakes: the supply's record against the link's truth.
TEST_F(JouledSim, a_dc_bus_over_two_can_buses_of_different_periods_meters_their_summed_power) {
  two_buses = true;
  extra_yaml = "dc_buses:\n  - {name: battery, brake_resistor: true}\n";
  axes_yaml = "    dc_bus: battery\n";
  ASSERT_NO_FATAL_FAILURE(start());
  const double before = truth(2, 4, "base", "0x2006");
  const Json first =
      control->call({{"cmd", "move"}, {"targets", {{"lift", 12.0}}}, {"duration", 0.6}, {"profile", "s-curve"}});
  ASSERT_TRUE(first.value("ok", false)) << first.dump();
  std::this_thread::sleep_for(300ms);
  const Json second = control->call(
      {{"cmd", "move"}, {"targets", {{"turn", -12.0}}}, {"duration", 0.6}, {"profile", "s-curve"}, {"wait", true}},
      20s);
  ASSERT_TRUE(second.value("ok", false)) << second.dump();
  Json rec;
  for (int i = 0; i < 100 && rec.is_null(); ++i) {
    const Json e = control->call({{"cmd", "energy"}, {"last", 4}});
    for (const Json& r : e.value("dc_bus_records", Json::array())) {
      if (r["moves"].size() == 2 && r["moves"][1] == second["move"]) rec = r;
    }
    if (rec.is_null()) std::this_thread::sleep_for(50ms);
  }
  ASSERT_FALSE(rec.is_null()) << output();
  std::this_thread::sleep_for(100ms);
  const double true_j = truth(2, 4, "base", "0x2006") - before;
  EXPECT_NEAR(truth(2, 4, "arm", "0x2006") - before, true_j, 1e-3 * true_j) << "both buses' drives are on the one link";
  std::printf("two CAN buses, one supply: %.5f J true, %.5f measured (burnt %.5f J)\n", true_j,
              rec["measured_battery_j"].get<double>(), rec["measured_burnt_j"].get<double>());
  // Summed over the slower bus's 4 ms, the sharing inside it looks more complete than the link's
  // 62.5 µs truth: 1.1-1.8 % below it here, 3 % allowed (1 % on one period, the test above).
  EXPECT_NEAR(rec["measured_battery_j"].get<double>(), true_j, 0.03 * true_j) << rec.dump();
  EXPECT_TRUE(rec["predicted_battery_j"].is_null()) << "two moves planned apart: no prediction of their overlap";
  const std::string metrics = control->call({{"cmd", "status"}}).dump();
  EXPECT_THAT(metrics, HasSubstr("\"dc_buses\""));
}

// On a kernel without SocketCAN (this machine's, natively), a CAN interface says how to try
// jouled without CAN.
TEST_F(JouledSim, a_kernel_without_can_points_to_the_simulated_bus) {
  const int fd = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (fd >= 0) {
    ::close(fd);
    GTEST_SKIP() << "this kernel has SocketCAN";
  }
  std::ofstream(dir + "/can.yaml")
      << "bus: {interface: can0}\naxes: [{name: a, node: 2, motor: {torque_constant: 0.1}}]\n"
      << "control: {socket: " << dir << "/can.sock, group: root}\n"
      << "log: {directory: " << dir << "/canlog}\n";
  Subprocess run({"sh", "-c", std::string(JOULED_EXE) + " --config " + dir + "/can.yaml 2>&1; echo rc=$?"});
  std::string out;
  for (int i = 0; i < 20 && out.find("rc=") == std::string::npos; ++i) {
    if (const auto line = run.read_line(std::chrono::milliseconds{500})) out += *line + "\n";
  }
  EXPECT_THAT(out, HasSubstr("this kernel has no SocketCAN support"));
  EXPECT_THAT(out, HasSubstr("bus.interface: sim (config/sim.yaml is the example robot)"));
  EXPECT_THAT(out, HasSubstr("rc=1"));
}

// A client waiting on a move that another client stops learns why it ended (joulectl's message
// names the axis, its result and the reason), with exit status 1.
TEST_F(JouledSim, a_waiting_joulectl_learns_why_its_move_ended) {
  ASSERT_NO_FATAL_FAILURE(start());
  const std::string ctl = std::string(JOULECTL_EXE) + " --socket " + dir + "/jouled.sock ";
  Subprocess waiting(
      {"sh", "-c",
       ctl + "move lift --to 20 --duration 5 --wait >" + dir + "/wait.out 2>&1; echo $? >" + dir + "/wait.rc"});
  // Into the move, then another client's stop.
  bool moving = false;
  for (int i = 0; i < 100 && !moving; ++i) {
    std::this_thread::sleep_for(50ms);
    const Json st = control->call({{"cmd", "status"}});
    moving = st["axes"][0].value("phase", "") == "moving";
  }
  ASSERT_TRUE(moving) << "the move never started";
  ASSERT_TRUE(control->call({{"cmd", "stop"}}).value("ok", false));
  for (int i = 0; i < 200 && !std::filesystem::exists(dir + "/wait.rc"); ++i) std::this_thread::sleep_for(50ms);
  const std::string out = read_file(dir + "/wait.out");
  EXPECT_EQ(read_file(dir + "/wait.rc"), "1\n") << out;
  EXPECT_THAT(out, HasSubstr("did not complete: axis 'lift' stopped (stop command)"));
}

// Issue 28: the drive's own window of a move (0x2003, latched from the first changed target to
// the first SYNC of a lasting rest) against jouled's record of it: the same move, so the same
// copper, within 2 % or the record's bound, in CSP and CSV, with friction. (Under a load, where
// the drive holds current around the move, 0x2000 would not be the move's: vdrive_unit_tests
// checks the window there.)
TEST_F(JouledSim, the_record_matches_the_drives_own_window_of_the_move) {
  ASSERT_NO_FATAL_FAILURE(start("",
                                "inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, "
                                "viscous: 1e-4, constant_torque: 0.005"));
  for (const auto& [axis, node] : {std::pair<const char*, unsigned>{"lift", 2}, {"turn", 3}}) {
    const Json m = control->call({{"cmd", "move"}, {"targets", {{axis, 6.0}}}, {"duration", 0.6}, {"wait", true}}, 20s);
    ASSERT_TRUE(m.value("ok", false)) << m.dump();
    std::this_thread::sleep_for(300ms);  // the drive's window closes after 50 ms at rest
    const Json& r = m["records"][0];
    const double window = truth(node, 1, "", "0x2003");
    const double measured = r["measured_copper_j"].get<double>(),
                 bound = r["measured_copper_j_uncertainty"].get<double>();
    std::printf("%s: measured %.6g ± %.2g J, the drive's window %.6g J over %.3f s\n", axis, measured, bound, window,
                truth(node, 9, "", "0x2003"));
    EXPECT_NEAR(measured, window, std::max(0.02 * window, bound)) << r.dump();
    EXPECT_NEAR(truth(node, 9, "", "0x2003"), 0.6, 0.1);  // the move and its settling
  }
}

// Issue 27: a retarget through the control protocol. A waiting client's two-axis move is taken
// over in the middle by another client's move with "replace": the first client's answer has both
// records ended `replaced` with their energy so far, the second's starts where the axes were
// (velocity included) and completes; the records, end to end, hold the drives' true copper.
TEST_F(JouledSim, a_retarget_takes_over_a_moving_two_axis_move_and_the_records_add_up_to_the_truth) {
  ASSERT_NO_FATAL_FAILURE(start());
  const double before_lift = truth(2, 1), before_turn = truth(3, 1);
  control->send_raw(
      Json{
          {"cmd", "move"}, {"id", 7}, {"targets", {{"lift", 20.0}, {"turn", -15.0}}}, {"duration", 1.0}, {"wait", true}}
          .dump() +
      "\n");
  Control other(dir + "/jouled.sock");
  // Into the move, by the daemon's own feedback.
  for (double at = 0.0; at < 6.0; std::this_thread::sleep_for(5ms)) {
    const Json st = other.call({{"cmd", "status"}});
    for (const Json& a : st["axes"])
      if (a["axis"] == "lift") at = a["position_rad"].get<double>();
  }
  const Json r = other.call({{"cmd", "move"},
                             {"targets", {{"lift", 4.0}, {"turn", 0.0}}},
                             {"duration", 0.8},
                             {"replace", true},
                             {"wait", true}},
                            20s);
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  std::optional<Json> first;
  while (auto a = control->next(5s)) {
    if (a->value("id", 0) == 7 && !a->value("accepted", false)) {
      first = a;
      break;
    }
  }
  ASSERT_TRUE(first) << "the replaced move's client got no answer";
  EXPECT_FALSE(first->value("ok", true)) << "a replaced move did not complete: " << first->dump();
  double measured_lift = 0.0, measured_turn = 0.0;
  for (const Json& rec : (*first)["records"]) {
    EXPECT_EQ(rec["result"], "replaced") << rec.dump();
    EXPECT_EQ(rec["reason"], "replaced by a new move") << rec.dump();
    (rec["axis"] == "lift" ? measured_lift : measured_turn) += rec["measured_copper_j"].get<double>();
  }
  for (const Json& rec : r["records"]) {
    EXPECT_EQ(rec["result"], "completed") << rec.dump();
    EXPECT_EQ(rec["timing"], "from-state") << rec.dump();
    EXPECT_GT(std::abs(rec["start_velocity_rad_s"].get<double>()), 5.0) << rec.dump();
    EXPECT_NEAR(rec["final_position_rad"].get<double>(), rec["axis"] == "lift" ? 4.0 : 0.0, 2e-3) << rec.dump();
    (rec["axis"] == "lift" ? measured_lift : measured_turn) += rec["measured_copper_j"].get<double>();
  }
  const double true_lift = truth(2, 1) - before_lift, true_turn = truth(3, 1) - before_turn;
  std::printf("lift: %.5f J in the records, %.5f J true; turn: %.5f J, %.5f J\n", measured_lift, true_lift,
              measured_turn, true_turn);
  EXPECT_NEAR(measured_lift, true_lift, 0.01 * true_lift);
  EXPECT_NEAR(measured_turn, true_turn, 0.01 * true_turn);
  // A paper kind cannot start from a moving state: refused, saying so.
  control->send_raw(Json{{"cmd", "move"}, {"id", 8}, {"targets", {{"lift", 20.0}}}, {"duration", 1.0}}.dump() + "\n");
  for (double at = 0.0; at < 6.0; std::this_thread::sleep_for(5ms)) {
    const Json st = other.call({{"cmd", "status"}});
    for (const Json& a : st["axes"])
      if (a["axis"] == "lift") at = a["position_rad"].get<double>();
  }
  const Json t = other.call(
      {{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.0}, {"replace", true}, {"profile", "trapezoid"}});
  EXPECT_FALSE(t.value("ok", true));
  EXPECT_THAT(t.value("error", ""), HasSubstr("cannot start from a moving state")) << t.dump();
  const Json n = other.call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.0}});
  EXPECT_THAT(n.value("error", ""), HasSubstr("\"replace\": true takes it over")) << n.dump();
}

// Issue 27: an s-curve can start from a moving state too (the double S at the limits): a retarget
// asked for one runs it from the moving reference, its record says so, its copper is the truth
// within 1 %, and it costs more than the optimal retarget from a like state. Without a jerk limit
// it is refused, saying what it needs.
TEST_F(JouledSim, an_s_curve_retarget_starts_from_the_moving_state) {
  limits_extra = ", jerk: 40000";
  ASSERT_NO_FATAL_FAILURE(start());
  Control other(dir + "/jouled.sock");
  std::map<std::string, double> copper;
  for (const char* kind : {"s-curve", "optimal"}) {
    const Json back =
        control->call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.0}, {"wait", true}}, 20s);
    ASSERT_TRUE(back.value("ok", false)) << back.dump();
    control->send_raw(Json{{"cmd", "move"}, {"targets", {{"lift", 20.0}}}, {"duration", 1.0}}.dump() + "\n");
    for (double at = 0.0; at < 6.0; std::this_thread::sleep_for(2ms)) {
      const Json st = other.call({{"cmd", "status"}});
      for (const Json& a : st["axes"])
        if (a["axis"] == "lift") at = a["position_rad"].get<double>();
    }
    const double before = truth(2, 1);
    const Json r = other.call({{"cmd", "move"},
                               {"targets", {{"lift", 10.0}}},
                               {"duration", 0.8},
                               {"replace", true},
                               {"profile", kind},
                               {"wait", true}},
                              20s);
    ASSERT_TRUE(r.value("ok", false)) << kind << ": " << r.dump();
    const Json& rec = r["records"][0];
    EXPECT_EQ(rec["result"], "completed") << rec.dump();
    EXPECT_EQ(rec["timing"], "from-state") << rec.dump();
    EXPECT_EQ(rec["profile"], kind) << rec.dump();
    EXPECT_GT(std::abs(rec["start_velocity_rad_s"].get<double>()), 5.0) << rec.dump();
    EXPECT_NEAR(rec["final_position_rad"].get<double>(), 10.0, 2e-3) << rec.dump();
    const double measured = rec["measured_copper_j"].get<double>(), true_j = truth(2, 1) - before;
    std::printf("%s retarget from %.2f rad/s: %.5f J measured, %.5f J true\n", kind,
                rec["start_velocity_rad_s"].get<double>(), measured, true_j);
    EXPECT_NEAR(measured, true_j, copper_tolerance(rec, true_j)) << rec.dump();
    copper[kind] = true_j;
    while (control->next(100ms)) {}
  }
  EXPECT_GT(copper["s-curve"], copper["optimal"]);
}

// Issue 27: a move through timed waypoints, both axes, as a motion planner sends a joint
// trajectory: one record per axis ("timing": "waypoints") that completes at the last waypoint,
// its copper the drives' truth within 1 % and the prediction's within 2 %; one axis at free times
// costs no more; a waypoint beyond a limit is refused naming it, the limit and the shortest end.
TEST_F(JouledSim, a_move_through_timed_waypoints_passes_them_and_measures_its_copper) {
  ASSERT_NO_FATAL_FAILURE(start());
  const Json waypoints = Json::array({Json{{"at_s", 0.4}, {"targets", {{"lift", 5.0}, {"turn", -3.0}}}},
                                      Json{{"at_s", 0.9}, {"targets", {{"lift", 2.0}, {"turn", 4.0}}}},
                                      Json{{"at_s", 1.5}, {"targets", {{"lift", 8.0}, {"turn", 0.0}}}}});
  const double before_lift = truth(2, 1), before_turn = truth(3, 1);
  const Json m = control->call({{"cmd", "move"}, {"waypoints", waypoints}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  const double true_lift = truth(2, 1) - before_lift, true_turn = truth(3, 1) - before_turn;
  ASSERT_EQ(m["records"].size(), 2U);
  for (const Json& r : m["records"]) {
    const bool lift = r["axis"] == "lift";
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_EQ(r["timing"], "waypoints") << r.dump();
    EXPECT_NEAR(r["duration_s"].get<double>(), 1.5, 1e-9) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), lift ? 8.0 : 0.0, 2e-3) << r.dump();
    const double measured = r["measured_copper_j"].get<double>(), predicted = r["predicted_copper_j"].get<double>();
    const double truth_j = lift ? true_lift : true_turn;
    std::printf("%s through 3 waypoints: %.5f J measured, %.5f J true, %.5f J predicted\n",
                r["axis"].get<std::string>().c_str(), measured, truth_j, predicted);
    EXPECT_NEAR(measured, truth_j, 0.01 * truth_j) << r.dump();
    EXPECT_NEAR(predicted, truth_j, 0.02 * truth_j) << r.dump();
  }
  // One axis, the times left to jouled: no more copper than at the times given.
  const Json back = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 0.0}, {"turn", 0.0}}}, {"duration", 1.0}, {"wait", true}}, 20s);
  ASSERT_TRUE(back.value("ok", false)) << back.dump();
  const Json timed = Json::array(
      {Json{{"at_s", 0.3}, {"targets", {{"lift", 6.0}}}}, Json{{"at_s", 1.2}, {"targets", {{"lift", 0.0}}}}});
  const Json free = Json::array({Json{{"targets", {{"lift", 6.0}}}}, Json{{"targets", {{"lift", 0.0}}}}});
  const Json t = control->call({{"cmd", "move"}, {"waypoints", timed}, {"wait", true}}, 20s);
  const Json f = control->call({{"cmd", "move"}, {"waypoints", free}, {"duration", 1.2}, {"wait", true}}, 20s);
  ASSERT_TRUE(t.value("ok", false)) << t.dump();
  ASSERT_TRUE(f.value("ok", false)) << f.dump();
  EXPECT_LT(f["records"][0]["predicted_copper_j"].get<double>(), t["records"][0]["predicted_copper_j"].get<double>());
  // Refusals: a waypoint beyond the velocity limit (200 rad/s), a waypoint without every axis,
  // times that do not increase.
  const Json fast = control->call({{"cmd", "move"},
                                   {"waypoints", Json::array({Json{{"at_s", 0.05}, {"targets", {{"lift", 40.0}}}},
                                                              Json{{"at_s", 0.5}, {"targets", {{"lift", 0.0}}}}})}});
  EXPECT_THAT(fast.value("error", ""), HasSubstr("waypoint 1 (at 0.05 s) is beyond its velocity limit")) << fast.dump();
  EXPECT_EQ(fast.value("binding_limit", ""), "velocity") << fast.dump();
  ASSERT_TRUE(fast.contains("minimum_duration_s")) << fast.dump();
  const Json stretched = control->call(
      {{"cmd", "move"},
       {"waypoints",
        Json::array({Json{{"at_s", 0.05 * fast["minimum_duration_s"].get<double>() / 0.5 * 1.001},
                          {"targets", {{"lift", 40.0}}}},
                     Json{{"at_s", fast["minimum_duration_s"].get<double>() * 1.001}, {"targets", {{"lift", 0.0}}}}})},
       {"wait", true}},
      20s);
  EXPECT_TRUE(stretched.value("ok", false)) << stretched.dump();
  // Two axes at free times, and at an auto duration within a deadline (no standby power here:
  // the energy falls as the move lengthens, so the deadline sets it).
  const Json two = Json::array(
      {Json{{"targets", {{"lift", 3.0}, {"turn", -2.0}}}}, Json{{"targets", {{"lift", 1.0}, {"turn", 1.0}}}}});
  const Json two_free = control->call({{"cmd", "move"}, {"waypoints", two}, {"duration", 1.0}, {"wait", true}}, 20s);
  ASSERT_TRUE(two_free.value("ok", false)) << two_free.dump();
  for (const Json& r : two_free["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_NEAR(r["duration_s"].get<double>(), 1.0, 1e-9) << r.dump();
  }
  const Json no_losses = control->call({{"cmd", "move"}, {"waypoints", two}, {"duration", "auto"}});
  EXPECT_THAT(no_losses.value("error", ""), HasSubstr("no fixed losses")) << no_losses.dump();
  const Json due = control->call(
      {{"cmd", "move"}, {"waypoints", two}, {"duration", "auto"}, {"deadline", 1.5}, {"wait", true}}, 20s);
  ASSERT_TRUE(due.value("ok", false)) << due.dump();
  for (const Json& r : due["records"]) EXPECT_NEAR(r["duration_s"].get<double>(), 1.5, 1e-9) << r.dump();
  const Json missing =
      control->call({{"cmd", "move"},
                     {"waypoints", Json::array({Json{{"at_s", 0.5}, {"targets", {{"lift", 1.0}}}},
                                                Json{{"at_s", 1.0}, {"targets", {{"lift", 0.0}, {"turn", 1.0}}}}})}});
  EXPECT_THAT(missing.value("error", ""), HasSubstr("every waypoint names every axis")) << missing.dump();
  const Json backwards =
      control->call({{"cmd", "move"},
                     {"waypoints", Json::array({Json{{"at_s", 1.0}, {"targets", {{"lift", 1.0}}}},
                                                Json{{"at_s", 0.5}, {"targets", {{"lift", 0.0}}}}})}});
  EXPECT_THAT(backwards.value("error", ""), HasSubstr("must increase")) << backwards.dump();
  const Json both =
      control->call({{"cmd", "move"}, {"targets", {{"lift", 1.0}}}, {"waypoints", free}, {"duration", 1.0}});
  EXPECT_THAT(both.value("error", ""), HasSubstr("give no \"targets\"")) << both.dump();
  // joulectl: the targets the end, --through the waypoints before them.
  Subprocess ctl({"sh", "-c",
                  std::string(JOULECTL_EXE) + " --socket " + dir +
                      "/jouled.sock move lift=0 turn=1 --through 0.3:lift=2,turn=-1 --duration 0.8 --wait 2>&1; "
                      "echo rc=$?"});
  std::string out;
  for (int i = 0; i < 40 && out.find("rc=") == std::string::npos; ++i) {
    if (const auto line = ctl.read_line(std::chrono::milliseconds{500})) out += *line + "\n";
  }
  EXPECT_THAT(out, HasSubstr("rc=0")) << out;
  const Json last = control->call({{"cmd", "energy"}, {"last", 2}});
  for (const Json& r : last["moves"]) EXPECT_EQ(r.value("timing", ""), "waypoints") << r.dump();
}

// Issue 27: an arm's joint through 10 timed waypoints under a jerk limit, as a motion planner's
// trajectory: one record that completes at the last one, its copper the drive's truth within 1 %;
// against the same path as stop-and-go (a rest-to-rest move to each waypoint in its interval), on
// the same drive, measured the same way, it costs less.
TEST_F(JouledSim, ten_waypoints_under_a_jerk_limit_cost_less_than_stopping_at_each) {
  limits_extra = ", jerk: 20000";
  ASSERT_NO_FATAL_FAILURE(start());
  Json waypoints = Json::array();
  std::vector<std::pair<double, double>> path;
  for (int i = 1; i <= 10; ++i) {
    const double at = 0.25 * i, rad = i == 10 ? 0.0 : 2.5 * std::sin(0.8 * i) + 0.3 * i;
    path.emplace_back(at, rad);
    waypoints.push_back(Json{{"at_s", at}, {"targets", {{"lift", rad}}}});
  }
  const double before = truth(2, 1);
  const Json m = control->call({{"cmd", "move"}, {"waypoints", waypoints}, {"wait", true}}, 30s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  const double through_truth = truth(2, 1) - before;
  const Json& r = m["records"][0];
  EXPECT_EQ(r["result"], "completed") << r.dump();
  EXPECT_EQ(r["timing"], "waypoints") << r.dump();
  EXPECT_NEAR(r["duration_s"].get<double>(), 2.5, 1e-9) << r.dump();
  EXPECT_NEAR(r["final_position_rad"].get<double>(), 0.0, 2e-3) << r.dump();
  const double through = r["measured_copper_j"].get<double>();
  EXPECT_NEAR(through, through_truth, copper_tolerance(r, through_truth)) << r.dump();
  EXPECT_NEAR(r["predicted_copper_j"].get<double>(), through_truth, 0.02 * through_truth) << r.dump();
  // Stop and go: each waypoint a rest-to-rest optimal move in its interval's time.
  double stop_and_go = 0.0, stop_and_go_truth = 0.0, stop_and_go_tolerance = 0.0, last_at = 0.0;
  for (const auto& [at, rad] : path) {
    const double b = truth(2, 1);
    const Json s =
        control->call({{"cmd", "move"}, {"targets", {{"lift", rad}}}, {"duration", at - last_at}, {"wait", true}}, 30s);
    ASSERT_TRUE(s.value("ok", false)) << s.dump();
    EXPECT_EQ(s["records"][0]["result"], "completed") << s.dump();
    const double true_j = truth(2, 1) - b;
    stop_and_go += s["records"][0]["measured_copper_j"].get<double>();
    stop_and_go_truth += true_j;
    stop_and_go_tolerance += copper_tolerance(s["records"][0], true_j);
    last_at = at;
  }
  std::printf(
      "10 waypoints in 2.5 s, jerk limit 20000 rad/s³: %.4f J measured (%.4f J true) through them, "
      "%.4f J (%.4f J true) stopping at each: %.2f times\n",
      through, through_truth, stop_and_go, stop_and_go_truth, stop_and_go_truth / through_truth);
  EXPECT_LT(through_truth, 0.5 * stop_and_go_truth);
  EXPECT_NEAR(stop_and_go, stop_and_go_truth, stop_and_go_tolerance);
}

// Issue 27: velocity commands through the control protocol, as a navigation stack sends them:
// both axes at 50 Hz for 10 s (a velocity that changes each second), then silence. The axes stop
// by themselves within the timeout plus the ramp, one record per axis ends "velocity command timed
// out", its copper the drives' truth within 1 %; a move during a jog replaces it.
TEST_F(JouledSim, a_50_hz_velocity_client_drives_both_axes_and_when_it_falls_silent_they_stop) {
  lift_yaml = "    velocity_commands: {timeout_ms: 300}\n";
  // A jerk limit, as a robot's base has: without one a change starts with a step of acceleration,
  // whose current the drive's samples cannot follow inside a period (the record says so).
  limits_extra = ", jerk: 100000";
  ASSERT_NO_FATAL_FAILURE(start());
  const double before_lift = truth(2, 1), before_turn = truth(3, 1);
  Control events(dir + "/jouled.sock");
  ASSERT_TRUE(events.call({{"cmd", "watch"}, {"period_ms", 60000}}).value("ok", false));
  const auto t0 = std::chrono::steady_clock::now();
  std::uint32_t first = 0;
  for (int k = 0; k < 500; ++k) {
    const double s = std::sin(0.5 * k / 50.0);
    const Json a = control->call({{"cmd", "velocity"}, {"velocities", {{"lift", 40.0 * s}, {"turn", -25.0 * s}}}});
    ASSERT_TRUE(a.value("ok", false)) << a.dump();
    if (k == 0) first = a["move"].get<std::uint32_t>();
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds{20 * (k + 1)});
  }
  const auto silent = std::chrono::steady_clock::now();
  std::optional<Json> done;
  while (auto e = events.next(5s)) {
    if (e->value("event", "") == "move" && e->value("move", 0U) == first) {
      done = e;
      break;
    }
  }
  ASSERT_TRUE(done) << "no record of the jog";
  const double stopped_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - silent).count();
  ASSERT_EQ((*done)["records"].size(), 2U) << done->dump();
  const double true_lift = truth(2, 1) - before_lift, true_turn = truth(3, 1) - before_turn;
  for (const Json& r : (*done)["records"]) {
    EXPECT_EQ(r["result"], "stopped") << r.dump();
    EXPECT_EQ(r["reason"], "velocity command timed out") << r.dump();
    EXPECT_EQ(r["profile"], "velocity") << r.dump();
    const double t = r["axis"] == "lift" ? true_lift : true_turn;
    std::printf("%s: jog of %.2f s, copper %.5f J measured, %.5f J true\n", r["axis"].get<std::string>().c_str(),
                r["elapsed_s"].get<double>(), r["measured_copper_j"].get<double>(), t);
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), t, copper_tolerance(r, t)) << r.dump();
    EXPECT_GT(r["elapsed_s"].get<double>(), 9.9);
  }
  // The lift's timeout is 300 ms, the turn's the default 500 ms: one command takes the shorter.
  std::printf("at rest %.3f s after the last command\n", stopped_s);
  EXPECT_LT(stopped_s, 0.3 + 0.2 + 1.0);  // the timeout, the ramp, and a loaded machine's slack
  const Json st = control->call({{"cmd", "status"}});
  for (const Json& a : st["axes"]) EXPECT_EQ(a["phase"], "holding") << a.dump();

  // A jog, then a plain move: the move replaces it.
  ASSERT_TRUE(
      control->call({{"cmd", "velocity"}, {"velocities", {{"lift", 20.0}}}, {"timeout_ms", 5000}}).value("ok", false));
  std::this_thread::sleep_for(200ms);
  const Json m = control->call({{"cmd", "move"}, {"targets", {{"lift", 0.0}}}, {"duration", 1.5}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  EXPECT_EQ(m["records"][0]["timing"], "from-state");
  // Refused with why: beyond the limit, an unknown axis, no number.
  EXPECT_THAT(control->call({{"cmd", "velocity"}, {"velocities", {{"lift", 500.0}}}}).value("error", ""),
              HasSubstr("beyond its limit 200 rad/s"));
  EXPECT_THAT(control->call({{"cmd", "velocity"}, {"velocities", {{"nope", 1.0}}}}).value("error", ""),
              HasSubstr("unknown axis 'nope'"));
  EXPECT_THAT(control->call({{"cmd", "velocity"}, {"velocities", {{"lift", "fast"}}}}).value("error", ""),
              HasSubstr("must be a number"));
  EXPECT_THAT(
      control->call({{"cmd", "velocity"}, {"velocities", {{"lift", 1.0}}}, {"timeout_ms", 0}}).value("error", ""),
      HasSubstr("timeout_ms"));
}

// Issue 28: joulectl's tables fit an 80-to-100-column terminal (status, a move's energy, energy),
// --wide shows every column; watch prints plain lines into a pipe, redraws in place on a terminal,
// and fails, saying so, when jouled goes away.
TEST_F(JouledSim, joulectl_tables_fit_100_columns_and_watch_fails_when_jouled_goes_away) {
  ASSERT_NO_FATAL_FAILURE(start());
  const std::string ctl = std::string(JOULECTL_EXE) + " --socket " + dir + "/jouled.sock ";
  auto run = [&](const std::string& args) {
    Subprocess p({"sh", "-c", ctl + args + " 2>&1"});
    std::string out;
    while (auto line = p.read_line(20s)) out += *line + "\n";
    EXPECT_EQ(p.wait(10s), 0) << args << ": " << out;
    return out;
  };
  auto widest = [](const std::string& text) {
    std::size_t w = 0;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) w = std::max(w, line.size());
    return w;
  };
  const std::string moved = run("move lift --to 2 --duration 1 --wait");
  const std::string status = run("status"), energy = run("energy");
  for (const std::string* out : {&moved, &status, &energy}) EXPECT_LE(widest(*out), 100U) << *out;
  EXPECT_THAT(status, HasSubstr("2/2 axes enabled, 0 moving"));
  EXPECT_THAT(status, HasSubstr("SYNC 2 ms from user space"));
  EXPECT_THAT(energy, HasSubstr("completed"));
  const std::string wide = run("--wide energy");
  EXPECT_THAT(wide, HasSubstr("no_regen_J"));
  EXPECT_GT(widest(wide), 100U);

  // Into a pipe: plain status lines, no escape sequences.
  const std::string piped = run("watch --seconds 0.6 --period-ms 200");
  EXPECT_THAT(piped, HasSubstr("axes enabled"));
  EXPECT_EQ(piped.find('\x1b'), std::string::npos);
  // On a terminal (script(1) gives it one): each status drawn from the top of a cleared screen.
  Subprocess terminal({"script", "-qec", ctl + "watch --seconds 0.6 --period-ms 200", "/dev/null"});
  std::string tty;
  while (auto line = terminal.read_line(20s)) tty += *line + "\n";
  EXPECT_EQ(terminal.wait(10s), 0) << tty;
  EXPECT_THAT(tty, HasSubstr("\x1b[H\x1b[J"));
  EXPECT_THAT(tty, HasSubstr("axes enabled"));

  // jouled goes away under a watch: it fails, and says why.
  Subprocess watching(
      {"sh", "-c", ctl + "watch --period-ms 100 >" + dir + "/watch.out 2>&1; echo $? >" + dir + "/watch.rc"});
  std::this_thread::sleep_for(500ms);
  daemon->signal(SIGTERM);
  daemon->wait(10s);
  for (int i = 0; i < 200 && !std::filesystem::exists(dir + "/watch.rc"); ++i) std::this_thread::sleep_for(50ms);
  EXPECT_EQ(read_file(dir + "/watch.rc"), "1\n");
  EXPECT_THAT(read_file(dir + "/watch.out"), HasSubstr("jouled went away"));
}

// Two simulated buses with different SYNC periods under one real-time thread: a move over both
// completes on both with each axis's energy against its own simulation's truth; each bus has its
// status; node 2 is on both, so SDO and NMT requests for it name the bus.
TEST_F(JouledSim, two_simulated_buses_with_their_own_periods_move_together) {
  two_buses = true;
  ASSERT_NO_FATAL_FAILURE(start());
  const Json st = control->call({{"cmd", "status"}});
  ASSERT_EQ(st["buses"].size(), 2U) << st.dump();
  EXPECT_EQ(st["buses"][0]["name"], "base");
  EXPECT_EQ(st["buses"][1]["period_ms"], 4.0);
  EXPECT_EQ(st["axes"][1]["bus"], "arm");
  for (const auto& a : st["axes"]) EXPECT_EQ(a["state"], "Operation enabled") << a.dump();
  EXPECT_THAT(control->call({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x2000"}, {"sub", 1}, {"type", "f64"}})
                  .value("error", ""),
              HasSubstr("node 2 is on more than one bus: name the bus (base, arm)"));
  EXPECT_THAT(control->call({{"cmd", "nmt"}, {"command", "start"}, {"node", 2}, {"bus", "wrist"}}).value("error", ""),
              HasSubstr("no bus 'wrist' (buses: base, arm)"));
  const double before_lift = truth(2, 1, "base"), before_turn = truth(2, 1, "arm");
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 8.0}, {"turn", -5.0}}}, {"duration", 0.6}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  ASSERT_EQ(m["records"].size(), 2U);
  const double true_lift = truth(2, 1, "base") - before_lift, true_turn = truth(2, 1, "arm") - before_turn;
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    const double truth_j = r["axis"] == "lift" ? true_lift : true_turn;
    EXPECT_NEAR(r["measured_copper_j"].get<double>(), truth_j, 0.01 * truth_j) << r.dump();
  }
  const Json after = control->call({{"cmd", "status"}});
  // Each bus's cycle ran at its own period: the arm's half as often as the base's.
  const double base_cycles = after["buses"][0]["cycle"].get<double>();
  const double arm_cycles = after["buses"][1]["cycle"].get<double>();
  EXPECT_NEAR(arm_cycles / base_cycles, 0.5, 0.05) << after.dump();
  EXPECT_THAT(output(), HasSubstr("SYNC every 2 ms on sim from user space; SYNC every 4 ms on sim"));
}

// homing.on_start: jouled homes the axis once it is enabled (method 34: the next index pulse,
// one motor turn up from where the simulated drive powers on), identify waits for it like a
// move, and the other axis is never held back.
TEST_F(JouledSim, homing_on_start_homes_the_axis_once_it_is_enabled_and_moves_follow) {
  lift_yaml = "    homing: {method: 34, speed_search: 20, speed_zero: 20, acceleration: 400, on_start: true}\n";
  ASSERT_NO_FATAL_FAILURE(start());
  // The homing ends when the drive is back in CSP: then jouled logs it, and the axis holds.
  for (int i = 0; i < 400 && output().find("axis 'lift': homed (method 34)") == std::string::npos; ++i)
    std::this_thread::sleep_for(50ms);
  ASSERT_THAT(output(), HasSubstr("axis 'lift': homed (method 34)"));
  Json st;
  for (int i = 0; i < 100; ++i) {
    st = control->call({{"cmd", "status"}});
    if (st["axes"][0].value("phase", "") == "holding") break;
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(st["axes"][0].value("homed", false)) << st.dump() << output();
  EXPECT_EQ(st["axes"][0].value("phase", ""), "holding");
  EXPECT_TRUE(st["axes"][1].value("homed", false));  // no homing: nothing to wait for
  // It stopped just past the index pulse at 2π, which now reads 0.
  EXPECT_GE(st["axes"][0]["position_rad"].get<double>(), 0.0);
  EXPECT_LT(st["axes"][0]["position_rad"].get<double>(), 2.0);
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", -1.0}, {"turn", 1.0}}}, {"duration", 0.5}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  EXPECT_EQ(m["records"][0]["result"], "completed");
  EXPECT_NEAR(m["records"][0]["final_position_rad"].get<double>(), -1.0, 2e-3);
  const Json again = control->call({{"cmd", "home"}, {"axes", {"turn"}}});
  EXPECT_THAT(again.value("error", ""), HasSubstr("axis 'turn' has no homing"));
  const Json none = control->call({{"cmd", "home"}});
  EXPECT_THAT(none.value("error", ""), HasSubstr("home needs \"axes\""));
}

TEST_F(JouledSim, a_missing_module_and_a_kernel_sync_on_the_simulated_bus_are_refused_with_what_to_do) {
  std::ofstream(dir + "/bad.yaml") << "bus: {interface: sim, sync: kernel}\naxes:\n  - {name: a, node: 2, motor: "
                                      "{inertia: 1e-4, resistance: 1, torque_constant: 0.1}}\n";
  Subprocess check({"sh", "-c", std::string(JOULED_EXE) + " --check --config " + dir + "/bad.yaml 2>&1"});
  std::string said;
  while (auto line = check.read_line(5s)) said += *line;
  EXPECT_EQ(check.wait(10s), 2);
  EXPECT_THAT(said, HasSubstr("bus.sync = kernel needs a CAN interface"));

  ::setenv("JOULE_SIM_MODULE", (dir + "/nowhere/joule-sim.so").c_str(), 1);
  start();  // the module is found in the build tree after the one named is not
  ::unsetenv("JOULE_SIM_MODULE");
}

// A full disk under moves.jsonl (here: the file is /dev/full): the move's answer and the journal
// say the records could not be written, status counts them held, `energy` still has them, and
// jouled keeps moving.
TEST_F(JouledSim, a_log_that_cannot_be_written_is_reported_to_the_client_and_the_records_are_kept) {
  std::filesystem::create_directories(dir + "/log");
  std::filesystem::create_symlink("/dev/full", dir + "/log/moves.jsonl");
  ASSERT_NO_FATAL_FAILURE(start());
  for (int move = 0; move < 2; ++move) {
    const Json m = control->call(
        {{"cmd", "move"}, {"targets", {{"lift", move == 0 ? 2.0 : 0.0}}}, {"duration", 0.3}, {"wait", true}}, 20s);
    ASSERT_TRUE(m.value("ok", false)) << m.dump();
    EXPECT_THAT(m.value("log_error", ""), HasSubstr("No space left on device")) << m.dump();
  }
  const Json st = control->call({{"cmd", "status"}});
  EXPECT_EQ(st["moves_log"]["held_lines"], 2) << st.dump();
  const Json energy = control->call({{"cmd", "energy"}});
  ASSERT_EQ(energy["moves"].size(), 2U) << energy.dump();
  EXPECT_EQ(energy["moves"][1]["target_rad"], 0.0);
  EXPECT_THAT(output(), HasSubstr("cannot write " + dir + "/log/moves.jsonl: No space left on device"));
}

// The value of one sample line (name{labels}) in a text exposition; NaN when it is not there.
double sample_value(const std::string& text, const std::string& series) {
  const std::size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return std::nan("");
  return std::stod(text.substr(at + series.size() + 2));
}

// metrics.textfile: the exposition node-exporter's textfile collector reads, rewritten atomically
// every period_ms, passes `promtool check metrics` (Debian's prometheus package), and its figures
// are jouled's own: the moves counted by result, the energy as status has it, the drives' states.
TEST_F(JouledSim, metrics_for_the_textfile_collector_pass_promtool_and_count_what_happened) {
  std::filesystem::create_directories(dir + "/metrics");
  const std::string prom = dir + "/metrics/joule.prom";
  extra_yaml = "metrics: {textfile: " + prom + ", period_ms: 200}\ndc_buses: [{name: battery}]\n";
  axes_yaml = "    dc_bus: battery\n";  // its families pass promtool too
  ASSERT_NO_FATAL_FAILURE(start());
  const Json m = control->call({{"cmd", "move"}, {"targets", {{"lift", 3.0}}}, {"duration", 0.4}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  const Json refused = control->call({{"cmd", "move"}, {"targets", {{"lift", 1e6}}}, {"duration", 0.1}});
  EXPECT_FALSE(refused.value("ok", true));
  const std::string moved = "joule_moves_total{axis=\"lift\",profile=\"optimal\",result=\"completed\"}";
  std::string text;
  for (int i = 0; i < 100 && std::isnan(sample_value(text, moved)); ++i) {
    std::this_thread::sleep_for(50ms);
    text = read_file(prom);
  }
  EXPECT_EQ(sample_value(text, moved), 1.0) << text;
  EXPECT_FALSE(std::filesystem::exists(prom + ".tmp"));

  // promtool reads the file as node-exporter would; it prints nothing when the file is clean.
  Subprocess check({"sh", "-c", "promtool check metrics < " + prom + " 2>&1"});
  std::string said;
  while (auto line = check.read_line(10s)) said += *line + "\n";
  EXPECT_EQ(check.wait(20s), 0) << said;
  EXPECT_EQ(said, "") << text;

  const Json st = control->call({{"cmd", "status"}});
  std::this_thread::sleep_for(500ms);  // two more periods: the file now has the same energy
  text = read_file(prom);
  const double copper = sample_value(text, "joule_energy_joules_total{axis=\"lift\",kind=\"copper\"}");
  EXPECT_NEAR(copper, st["axes"][0]["copper_j"].get<double>(), 1e-3 * copper + 1e-9) << text;
  EXPECT_GT(copper, 0.0);
  const double delivered = sample_value(text, "joule_energy_joules_total{axis=\"lift\",kind=\"electrical\"}");
  const double returned = sample_value(text, "joule_energy_returned_joules_total{axis=\"lift\",kind=\"electrical\"}");
  EXPECT_GT(returned, 0.0) << "the deceleration gives energy back";
  EXPECT_NEAR(delivered - returned, st["axes"][0]["electrical_j"].get<double>(), 1e-3 * delivered) << text;
  EXPECT_EQ(sample_value(text, "joule_drive_state{axis=\"turn\",state=\"operation_enabled\"}"), 1.0) << text;
  EXPECT_EQ(sample_value(text, "joule_drive_state{axis=\"turn\",state=\"fault\"}"), 0.0) << text;
  EXPECT_EQ(sample_value(text, "joule_heartbeat_lost_total{axis=\"lift\"}"), 0.0) << text;
  EXPECT_GT(sample_value(text, "joule_cycle_latency_seconds_count"), 100.0) << text;
  EXPECT_EQ(sample_value(text, "joule_move_energy_error_ratio_count{kind=\"copper\"}"), 1.0) << text;
  EXPECT_GT(sample_value(text, "joule_bus_frames_total{bus=\"sim\",direction=\"tx\"}"), 100.0) << text;
  // The supply: the axes' summed power, drawn and returned (no brake resistor), as the status has it.
  const double drawn = sample_value(text, "joule_dc_bus_energy_joules_total{dc_bus=\"battery\",kind=\"drawn\"}");
  EXPECT_GT(drawn, 0.0) << text;
  EXPECT_NEAR(drawn, st["dc_buses"][0]["drawn_j"].get<double>(), 1e-3 * drawn) << text;
  EXPECT_GT(sample_value(text, "joule_dc_bus_energy_joules_total{dc_bus=\"battery\",kind=\"returned\"}"), 0.0);
}

// A datagram socket standing in for journald's /run/systemd/journal/socket: it reads the native
// protocol (KEY=value lines, and KEY, a 64-bit little-endian length and the bytes for a value
// with a newline) into one map per entry.
class FakeJournal {
 public:
  using Entry = std::map<std::string, std::string>;
  explicit FakeJournal(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    ok_ = fd_ >= 0 && ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~FakeJournal() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool ok() const { return ok_; }
  std::optional<Entry> next(std::chrono::milliseconds timeout) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) != 1) return std::nullopt;
    std::string buf(256 * 1024, '\0');
    const ssize_t n = ::recv(fd_, buf.data(), buf.size(), 0);
    if (n <= 0) return std::nullopt;
    buf.resize(static_cast<std::size_t>(n));
    Entry e;
    std::size_t at = 0;
    while (at < buf.size()) {
      const std::size_t eq = buf.find_first_of("=\n", at);
      if (eq == std::string::npos) break;
      const std::string key = buf.substr(at, eq - at);
      if (buf[eq] == '=') {
        const std::size_t end = buf.find('\n', eq);
        e[key] = buf.substr(eq + 1, end - eq - 1);
        at = end == std::string::npos ? buf.size() : end + 1;
      } else {
        std::uint64_t len = 0;
        for (std::size_t k = 8; k-- > 0;) len = len << 8 | static_cast<unsigned char>(buf[eq + 1 + k]);
        e[key] = buf.substr(eq + 9, len);
        at = eq + 9 + len + 1;
      }
    }
    return e;
  }
  // The next entry with this MESSAGE_ID (others are kept in `seen`).
  std::optional<Entry> wait_for(const std::string& id, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      auto e = next(std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()));
      if (!e) break;
      seen.push_back(*e);
      if ((*e)["MESSAGE_ID"] == id) return e;
    }
    return std::nullopt;
  }
  std::vector<Entry> seen;

 private:
  int fd_ = -1;
  bool ok_ = false;
};

// Under systemd (JOURNAL_STREAM names jouled's stderr) every message is a journal entry with
// fields: jouled runs in a private mount namespace whose /run/systemd/journal is this test's
// directory, so sd_journal_sendv reaches the test's socket as it would reach journald. The start,
// a move (AXIS, NODE, MOVE, RESULT, ENERGY_J), a drive fault with its EMCY code, and the stop are
// read back with their MESSAGE_IDs and priorities; nothing goes to stderr.
TEST_F(JouledSim, under_systemd_each_message_is_a_journal_entry_with_fields) {
  ASSERT_EQ(::geteuid(), 0U) << "a private mount namespace needs root (CI runs as root)";
  std::filesystem::create_directories(dir + "/journal");
  FakeJournal journal(dir + "/journal/socket");
  ASSERT_TRUE(journal.ok()) << std::strerror(errno);
  std::ofstream(dir + "/run.sh") << "set -e\n"
                                    "mount -t tmpfs tmpfs /run\n"
                                    "mkdir -p /run/systemd/journal\n"
                                    "mount --bind \"$1/journal\" /run/systemd/journal\n"
                                    "exec 2>\"$1/jouled.log\"\n"
                                    "JOURNAL_STREAM=$(stat -L -c %d:%i /proc/self/fd/2)\n"
                                    "export JOURNAL_STREAM\n"
                                    "exec \"$2\" --config \"$1/joule.yaml\"\n";
  command = "exec unshare -m --propagation private sh " + dir + "/run.sh " + dir + " " + JOULED_EXE;
  ready_in_log = false;
  ASSERT_NO_FATAL_FAILURE(start());
  auto ready = journal.wait_for("8479f83c6d3a4d78a1eb9f325386d8c8", 20s);
  ASSERT_TRUE(ready) << output();
  EXPECT_THAT((*ready)["MESSAGE"], HasSubstr("ready: 2 axes enabled"));
  EXPECT_EQ((*ready)["PRIORITY"], "6");
  EXPECT_EQ((*ready)["SYSLOG_IDENTIFIER"], "jouled");
  bool configured = false;
  for (auto& e : journal.seen) configured = configured || (e["AXIS"] == "turn" && e["NODE"] == "3");
  EXPECT_TRUE(configured) << "the set-up messages name their axis";

  const Json m = control->call({{"cmd", "move"}, {"targets", {{"lift", 2.0}}}, {"duration", 0.3}, {"wait", true}}, 20s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump();
  auto moved = journal.wait_for("52eb440886784a2a9f4363af2ecdc366", 10s);
  ASSERT_TRUE(moved);
  EXPECT_EQ((*moved)["AXIS"], "lift");
  EXPECT_EQ((*moved)["NODE"], "2");
  EXPECT_EQ((*moved)["MOVE"], std::to_string(m["move"].get<int>()));
  EXPECT_EQ((*moved)["RESULT"], "completed");
  EXPECT_NEAR(std::stod((*moved)["ENERGY_J"]), m["records"][0]["measured_electrical_j"].get<double>(), 1e-6);

  // A drive fault (the simulated drive's test object raises one): EMCY and fault entries.
  const Json w = control->call(
      {{"cmd", "sdo-write"}, {"node", 3}, {"index", "0x2100"}, {"sub", 3}, {"type", "u16"}, {"value", 0x2310}});
  ASSERT_TRUE(w.value("ok", false)) << w.dump();
  auto fault = journal.wait_for("16fa738b8ebe4e5ba15f1eb48714c7a5", 10s);
  ASSERT_TRUE(fault);
  EXPECT_EQ((*fault)["AXIS"], "turn");
  EXPECT_EQ((*fault)["EMCY"], "0x2310");
  EXPECT_EQ((*fault)["PRIORITY"], "3");
  bool emcy = false;
  for (auto& e : journal.seen)
    emcy = emcy || (e["MESSAGE_ID"] == "d7e31a67af9049a9b2d05c27390f37e1" && e["EMCY"] == "0x2310");
  EXPECT_TRUE(emcy);

  daemon->signal(SIGTERM);
  EXPECT_EQ(daemon->wait(15s), 0);
  daemon.reset();
  EXPECT_TRUE(journal.wait_for("91d1fa59571a47cea2e91976a819106e", 5s)) << "the stop is an entry";
  EXPECT_EQ(output(), "") << "stderr stays empty under the journal";
}

// joulectl's bash completion, run by bash as it would be on a Tab: subcommands, options and their
// values, and the axis names, which come from the running jouled (through joulectl status).
TEST_F(JouledSim, bash_completion_offers_subcommands_options_and_the_running_jouleds_axes) {
  ASSERT_NO_FATAL_FAILURE(start());
  auto complete = [&](const std::string& words) {
    const std::string script = "PATH=" + std::filesystem::path(JOULECTL_EXE).parent_path().string() +
                               ":$PATH; source " JOULE_SOURCE_DIR "/contrib/joulectl.bash-completion; COMP_WORDS=(" +
                               words + "); COMP_CWORD=$((${#COMP_WORDS[@]} - 1)); _joulectl; echo \"${COMPREPLY[*]}\"";
    std::ofstream(dir + "/complete.sh") << script << "\n";
    Subprocess bash({"bash", dir + "/complete.sh"});
    std::string said;
    while (auto line = bash.read_line(10s)) said += *line;
    EXPECT_EQ(bash.wait(10s), 0) << words;
    return said;
  };
  const std::string socket = dir + "/jouled.sock";
  EXPECT_EQ(complete("joulectl mo"), "move");
  EXPECT_EQ(complete("joulectl --socket " + socket + " enable ''"),
            "lift turn --iface -i --socket -s --json --wide --timeout --retries --block --no-block --bus -b --help");
  EXPECT_EQ(complete("joulectl -s " + socket + " move l"), "lift");
  EXPECT_EQ(complete("joulectl -s " + socket + " move lift --to 1 --profile s-"), "s-curve");
  EXPECT_EQ(complete("joulectl -s " + socket + " identify t"), "turn");
  EXPECT_EQ(complete("joulectl -s " + socket + " identify turn ''"), "") << "one axis only";
  EXPECT_EQ(complete("joulectl -s " + socket + " --bus ''"), "sim") << "the buses by name";
  EXPECT_EQ(complete("joulectl -s " + socket + " --bus sim sd"), "sdo") << "the bus's name is not the command";
  EXPECT_EQ(complete("joulectl sdo read 2 0x6041 0 u1"), "u16");
  EXPECT_EQ(complete("joulectl nmt reset-"), "reset-comm");
  EXPECT_EQ(complete("joulectl -s " + dir + "/nowhere.sock stop ''").find("lift"), std::string::npos)
      << "no jouled there: no axes, and no error";
}

// joulectl identify's request on the simulated drives, whose motors are the configured ones: J,
// b and τc over wide seeded ranges come back within the tolerances, the plot is written,
// --apply replaces the model the planner uses, and what is not allowed is refused.
TEST_F(JouledSim, identify_recovers_the_simulated_motors_mechanics_and_applies_them) {
  const std::uint64_t seed = joule::testing::test_seed("jouled_sim_identify");
  std::mt19937_64 rng(seed);
  const double inertia = joule::testing::log_uniform(rng, 1e-5, 1e-2);
  const double viscous = joule::testing::uniform(rng, 0.0, 1e-3);
  const double coulomb = joule::testing::uniform(rng, 0.0, 0.05);
  char motor[200];
  std::snprintf(motor, sizeof motor,
                "inertia: %.9g, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, viscous: %.9g, "
                "constant_torque: %.9g",
                inertia, viscous, coulomb);
  ASSERT_NO_FATAL_FAILURE(start("", motor));
  SCOPED_TRACE(::testing::Message() << "seed " << seed << ": J " << inertia << " b " << viscous << " tc " << coulomb);
  const Json refused = control->call({{"cmd", "identify"}, {"axis", "lift"}, {"travel_rad", 1e9}});
  EXPECT_THAT(refused.value("error", ""), HasSubstr("travel_rad must be in"));
  const Json unknown = control->call({{"cmd", "identify"}, {"axis", "arm"}});
  EXPECT_THAT(unknown.value("error", ""), HasSubstr("unknown axis 'arm'"));

  control->send_raw(
      Json{{"id", 77}, {"cmd", "identify"}, {"axis", "lift"}, {"travel_rad", 3.0}, {"apply", true}}.dump() + "\n");
  Control other(dir + "/jouled.sock");
  bool accepted = false;
  std::optional<Json> fit;
  for (int i = 0; i < 120 && !fit; ++i) {
    const auto a = control->next(1s);
    if (!a || !a->is_object() || a->value("id", 0) != 77) continue;
    if (!a->value("accepted", false)) {
      fit = *a;
    } else if (!accepted) {
      accepted = true;
      EXPECT_THAT(other.call({{"cmd", "identify"}, {"axis", "turn"}}).value("error", ""), HasSubstr("one at a time"));
    }
  }
  EXPECT_TRUE(accepted);
  ASSERT_TRUE(fit) << output();
  std::printf("identified: %s\n", fit->dump().c_str());
  EXPECT_TRUE(fit->value("ok", false)) << fit->dump();
  EXPECT_TRUE(fit->value("applied", false)) << fit->dump();
  EXPECT_FALSE(fit->contains("problem")) << fit->dump();
  EXPECT_NEAR((*fit)["inertia_kg_m2"].get<double>(), inertia, 0.02 * inertia);
  auto within = [](double got, double want, double stderr_, double floor) {
    return std::abs(got - want) <= std::max({0.05 * std::abs(want), 2 * stderr_, floor});
  };
  const double top = (*fit)["max_speed_rad_s"].get<double>();
  EXPECT_TRUE(within((*fit)["viscous_nm_s_rad"].get<double>(), viscous, (*fit)["viscous_nm_s_rad_stderr"].get<double>(),
                     3e-4 / top));
  EXPECT_TRUE(within((*fit)["coulomb_nm"].get<double>(), coulomb, (*fit)["coulomb_nm_stderr"].get<double>(), 3e-4));
  EXPECT_TRUE(within((*fit)["load_nm"].get<double>(), 0.0, (*fit)["load_nm_stderr"].get<double>(), 3e-4));
  EXPECT_GT((*fit)["r2"].get<double>(), 0.99);
  EXPECT_TRUE(std::filesystem::exists((*fit)["svg"].get<std::string>()));
  EXPECT_THAT((*fit)["motor_yaml"].get<std::string>(), HasSubstr("motor: {inertia: "));
  EXPECT_THAT(output(), HasSubstr("axis 'lift': identified J"));
  // The excitation moves are moves like any other: in moves.jsonl with their energy.
  const Json energy = control->call({{"cmd", "energy"}, {"last", 8}});
  EXPECT_EQ(energy["moves"].size(), 8U);
}

// Issue 28: identify on the simulated bus at 4096, 16 384 and 2^20 counts (the issue found b 3.7
// times the configured 1e-5 and a negative one written as 0). At every resolution the inertia is
// found; with the default travel (1 rad) the viscous friction is found or the answer says why not
// and it is not applied; with 6 rad of travel it is found, within 5 % or three standard errors.
// (On a coarse encoder the simulated drive filters its targets and lags them by 2/w, 24 ms at
// 4096 counts: the faster excitation needs a following error limit that allows that lag.)
struct EncoderCase {
  const char* counts;
  const char* following_error;
};

class JouledSimEncoder : public JouledSim, public ::testing::WithParamInterface<EncoderCase> {
 protected:
  Json identify(double travel_rad) {
    control->send_raw(
        Json{{"id", 5}, {"cmd", "identify"}, {"axis", "lift"}, {"apply", true}, {"travel_rad", travel_rad}}.dump() +
        "\n");
    for (int i = 0; i < 120; ++i) {
      const auto a = control->next(1s);
      if (a && a->is_object() && a->value("id", 0) == 5 && !a->value("accepted", false)) return *a;
    }
    return Json{};
  }
};

TEST_P(JouledSimEncoder, identify_finds_the_friction_or_says_why_not) {
  encoder = GetParam().counts;
  limits_extra = std::string(", following_error: ") + GetParam().following_error;
  ASSERT_NO_FATAL_FAILURE(
      start("", "inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, viscous: 1.0e-5"));
  for (const double travel : {1.0, 6.0}) {
    const Json fit = identify(travel);
    std::printf("%s counts, %g rad: %s\n", encoder.c_str(), travel, fit.dump().c_str());
    ASSERT_TRUE(fit.contains("inertia_kg_m2")) << fit.dump() << output();
    EXPECT_NEAR(fit["inertia_kg_m2"].get<double>(), 1e-4, 2e-6) << fit.dump();
    const double b = fit["viscous_nm_s_rad"].get<double>(), b_stderr = fit["viscous_nm_s_rad_stderr"].get<double>();
    if (!fit.value("ok", false)) {
      EXPECT_LT(travel, 6.0) << fit.dump();
      EXPECT_FALSE(fit.value("applied", true)) << fit.dump();
      EXPECT_THAT(fit.value("error", ""), AnyOf(HasSubstr("not determined"), HasSubstr("negative"))) << fit.dump();
    } else {
      EXPECT_TRUE(fit.value("applied", false)) << fit.dump();
      EXPECT_LE(std::abs(b - 1e-5), std::max(0.05e-5, 3.0 * b_stderr)) << fit.dump();
      EXPECT_GE(b, 0.0);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Encoders, JouledSimEncoder,
                         ::testing::Values(EncoderCase{"4096", "3"}, EncoderCase{"16384", "1.5"},
                                           EncoderCase{"1048576", "0.5"}));

}  // namespace
}  // namespace joule
