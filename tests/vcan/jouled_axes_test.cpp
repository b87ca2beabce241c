// SPDX-License-Identifier: Apache-2.0
// jouled's axes and buses on real SocketCAN (jouled_fixture.hpp): a vertical axis and its holding
// brake, every homing method, and two buses moving together and faulting apart.
#include "jouled_fixture.hpp"

namespace joule::vcan {
namespace {

class VerticalAxis : public Jouled {
 protected:
  void start_vertical() {
    std::ofstream(dir + "/drives.yaml") << "drives:\n"
                                           "  - {node: 2, encoder: 1048576, motor: "
                                        << kMotor
                                        << ", brake: {torque: 0.5, engage_ms: 30, release_ms: 50}}\n"
                                           "  - {node: 3, encoder: 1048576, motor: "
                                        << kMotor
                                        << ", brake: {torque: 0.5, engage_ms: 30, release_ms: 50, power_off_delay_ms: "
                                           "150}}\n"
                                           "  - {node: 4, encoder: 1048576, motor: "
                                        << kMotor << ", brake: {torque: 0.5, engage_ms: 30, release_ms: 50}}\n";
    vdrive_extra = {"--real-time", "--config", dir + "/drives.yaml", "--energy-file", dir + "/truth.jsonl"};
    drives_from_config = true;
    const std::string holding = "    quick_stop: {option_code: 6}\n";
    ASSERT_NO_FATAL_FAILURE(
        start({{"a", 2, "csp", "    brake: {control: jouled, engage_delay_ms: 100, release_delay_ms: 600}\n" + holding},
               {"b", 3, "csp", "    brake: {control: drive, engage_delay_ms: 100, release_delay_ms: 100}\n" + holding},
               {"c", 4, "csp"}}));
  }
  bool brakes_released(std::chrono::seconds timeout) {
    for (auto end = std::chrono::steady_clock::now() + timeout; std::chrono::steady_clock::now() < end;) {
      const Json st = control->call({{"cmd", "status"}});
      if (st["axes"][0].value("brake", "") == "released" && st["axes"][1].value("brake", "") == "released") return true;
      std::this_thread::sleep_for(50ms);
    }
    return false;
  }
  static constexpr const char* kMotor =
      "{inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, load: 0.05, current_limit: 9}";
  static constexpr double kHeld = 0.01;  // rad at the motor
};

TEST_F(VerticalAxis, a_disable_and_jouleds_stop_never_drop_a_braked_axis) {
  ASSERT_NO_FATAL_FAILURE(start_vertical());
  ASSERT_TRUE(brakes_released(5s)) << control->call({{"cmd", "status"}}).dump();
  const Json m = move({{"a", 1.0}, {"b", 1.0}, {"c", 1.0}}, {{"duration", 0.5}});
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();

  const auto moved = truth_positions();
  const Json off = control->call({{"cmd", "disable"}, {"wait", true}}, 10s);
  EXPECT_TRUE(off.value("ok", false)) << off.dump();
  const Json st = control->call({{"cmd", "status"}});
  EXPECT_EQ(st["axes"][0]["brake"], "engaged") << st.dump();
  std::this_thread::sleep_for(1s);
  const auto later = truth_positions();
  EXPECT_NEAR(moved.at(2), 1.0, 0.05);
  EXPECT_NEAR(later.at(2), moved.at(2), kHeld) << "jouled's brake";
  EXPECT_NEAR(later.at(3), moved.at(3), kHeld) << "the drive's brake";
  EXPECT_GT(std::abs(later.at(4) - moved.at(4)), 5 * kHeld) << "powered off before its brake closed: it sags";
  std::printf("disable: a moved %.5f rad, b %.5f, c (no brake sequence) %.4f\n", later.at(2) - moved.at(2),
              later.at(3) - moved.at(3), later.at(4) - moved.at(4));

  // A move while a's brake is still being released (600 ms) is refused. A loaded machine may
  // take longer than that between the enable's answer and the move: a move accepted then must
  // have found the brake released, and the check is tried again (three times at most).
  bool judged = false;
  for (int attempt = 0; attempt < 3 && !judged; ++attempt) {
    if (attempt > 0) {
      ASSERT_TRUE(control->call({{"cmd", "disable"}, {"axes", {"a"}}, {"wait", true}}, 10s).value("ok", false));
    }
    const Json on = control->call({{"cmd", "enable"}, {"axes", {"a", "b"}}, {"wait", true}}, 10s);
    ASSERT_TRUE(on.value("ok", false)) << on.dump();
    const Json early = move({{"a", 0.5}}, {{"duration", 0.5}});
    if (early.value("ok", false)) {
      EXPECT_EQ(early["records"][0]["result"], "completed") << "a move before the brake is released: " << early.dump();
      continue;
    }
    judged = true;
    EXPECT_THAT(early.value("error", ""), HasSubstr("brake"))
        << "a move before the brake is released: " << early.dump();
  }
  EXPECT_TRUE(judged) << "every move came after the brake was released";
  ASSERT_TRUE(brakes_released(5s));
  const Json back = move({{"a", 0.5}, {"b", 0.5}}, {{"duration", 0.5}});
  EXPECT_TRUE(back.value("ok", false)) << back.dump();

  daemon->signal(SIGTERM);
  EXPECT_EQ(daemon->wait(15s), 0) << output();
  daemon.reset();
  const auto stopped = truth_positions();
  std::this_thread::sleep_for(1s);
  const auto after = truth_positions();
  EXPECT_NEAR(stopped.at(2), 0.5, 0.05);
  EXPECT_NEAR(after.at(2), stopped.at(2), kHeld) << "jouled's brake through SIGTERM";
  EXPECT_NEAR(after.at(3), stopped.at(3), kHeld) << "the drive's brake through SIGTERM";
  EXPECT_THAT(output(), HasSubstr("brake engaged"));
  std::printf("SIGTERM: a moved %.5f rad, b %.5f\n", after.at(2) - stopped.at(2), after.at(3) - stopped.at(3));
}

// jouled dies (kill -9): the drives lose its heartbeat and quick-stop (0x6007 = 3); with 0x605A =
// 6 from quick_stop.option_code they stay in Quick Stop Active holding the load, while the
// drive without it (0x605A = 2: disable once stopped) lets its load sag before its brake closes.
TEST_F(VerticalAxis, a_dead_jouled_leaves_the_axes_held_by_their_quick_stop) {
  ASSERT_NO_FATAL_FAILURE(start_vertical());
  ASSERT_TRUE(brakes_released(5s));
  ASSERT_TRUE(move({{"a", 1.0}, {"b", 1.0}, {"c", 1.0}}, {{"duration", 0.5}}).value("ok", false));
  const auto before = truth_positions();
  daemon->signal(SIGKILL);
  daemon->wait(5s);
  daemon.reset();
  // The drives notice in 1.5 s, then quick-stop and do what 0x605A says: waited for until c, which
  // powers off at once, has sagged (10 s at most); a second later a and b are still where they were.
  auto after = truth_positions();
  for (int i = 0; i < 100 && std::abs(after.at(4) - before.at(4)) <= 5 * kHeld; ++i) {
    std::this_thread::sleep_for(100ms);
    after = truth_positions();
  }
  std::this_thread::sleep_for(1s);  // ... and stay there, held by their quick stop
  after = truth_positions();
  EXPECT_NEAR(after.at(2), before.at(2), kHeld);
  EXPECT_NEAR(after.at(3), before.at(3), kHeld);
  EXPECT_GT(std::abs(after.at(4) - before.at(4)), 5 * kHeld) << "0x605A = 2: disabled at once, the load sags";
  std::printf("kill -9: a moved %.5f rad, b %.5f, c %.4f\n", after.at(2) - before.at(2), after.at(3) - before.at(3),
              after.at(4) - before.at(4));
}

// Homing on vcan through jouled and joulectl: one joule-vdrive drive per method (1-4, 17-20, 33,
// 34, 35, 37) on the same machine (limit switches at -6 and 7 rad, home switch at 3 rad, index
// pulse at 0.4 rad in every turn, the motor at 0 at power-on), homed at once with `joulectl
// home`; one drive without a home switch (method 19 runs into the positive limit: a homing error)
// and one without a negative limit switch (method 17 searches until homing.timeout_ms). Until an
// axis is homed its moves are refused; afterwards jouled's position is the emulator's own less
// the home the standard defines for the method and the offset, and a move to 0 goes to the zero.
TEST_F(Jouled, every_homing_method_homes_on_vcan_and_moves_wait_for_it) {
  const double kTwoPi = 2.0 * 3.14159265358979323846;
  const double neg = -6.0, pos = 7.0, home = 3.0, phase = 0.4, offset = 0.25;
  auto above = [&](double p) { return phase + (std::floor((p - phase) / kTwoPi) + 1.0) * kTwoPi; };
  auto below = [&](double p) { return phase + std::ceil((p - phase) / kTwoPi - 1.0) * kTwoPi; };
  const std::vector<std::pair<int, double>> methods = {
      {1, above(neg)}, {2, below(pos)}, {3, below(home)}, {4, above(home)}, {17, neg}, {18, pos},
      {19, home},      {20, home},      {33, below(0)},   {34, above(0)},   {35, 0.0}, {37, 0.0}};
  std::ostringstream drives;
  drives << "drives:\n";
  std::vector<AxisSpec> axes;
  std::vector<std::string> names;
  const std::string speeds = "speed_search: 8, speed_zero: 2, acceleration: 100, offset: 0.25";
  for (std::size_t i = 0; i < methods.size(); ++i) {
    const unsigned node = 2 + static_cast<unsigned>(i);
    drives << "  - {node: " << node << ", encoder: 1048576, switches: {negative_limit: -6, positive_limit: 7, home: 3, "
           << "index_phase: 0.4}}\n";
    names.push_back("m" + std::to_string(methods[i].first));
    axes.push_back({names.back(), node, "csp",
                    "    homing: {method: " + std::to_string(methods[i].first) + ", " + speeds + "}\n"});
  }
  drives << "  - {node: 14, encoder: 1048576, switches: {negative_limit: -6, positive_limit: 7, index_phase: 0.4}}\n"
         << "  - {node: 15, encoder: 1048576, switches: {positive_limit: 7, home: 3, index_phase: 0.4}}\n";
  axes.push_back({"noswitch", 14, "csp", "    homing: {method: 19, " + speeds + "}\n"});
  axes.push_back({"nolimit", 15, "csp", "    homing: {method: 17, " + speeds + ", timeout_ms: 1500}\n"});
  std::ofstream(dir + "/drives.yaml") << drives.str();
  vdrive_extra = {"--sync-stepped", "--config", dir + "/drives.yaml", "--energy-file", dir + "/truth.jsonl"};
  drives_from_config = true;
  sync_period_ms = "10";  // 14 axes
  ASSERT_NO_FATAL_FAILURE(start(axes));

  Json st = control->call({{"cmd", "status"}});
  for (const Json& a : st["axes"]) EXPECT_FALSE(a.value("homed", true)) << a.dump();
  const Json refused = move({{"m19", 1.0}}, {{"duration", 0.5}});
  EXPECT_FALSE(refused.value("ok", true));
  EXPECT_THAT(refused.value("error", ""), HasSubstr("is not homed")) << refused.dump();

  std::vector<std::string> argv{JOULECTL_EXE, "--socket", dir + "/jouled.sock", "home"};
  for (const auto& n : names) argv.push_back(n);
  argv.push_back("noswitch");
  argv.push_back("nolimit");
  Subprocess ctl(argv);
  std::string printed;
  while (auto line = ctl.read_line(120s)) printed += *line + "\n";
  EXPECT_EQ(ctl.wait(5s), 1) << printed;  // two axes were not homed
  std::printf("%s", printed.c_str());
  EXPECT_THAT(printed, HasSubstr("noswitch   not homed: the drive reported a homing error"));
  EXPECT_THAT(printed, HasSubstr("nolimit    not homed: homing took longer than homing.timeout_ms"));

  st = control->call({{"cmd", "status"}});
  const auto truth = truth_positions(14);
  for (std::size_t i = 0; i < methods.size(); ++i) {
    const Json& a = st["axes"][i];
    SCOPED_TRACE(names[i]);
    EXPECT_THAT(printed, HasSubstr(names[i] + std::string(10 - names[i].size(), ' ') + " homed in"));
    EXPECT_TRUE(a.value("homed", false)) << a.dump();
    EXPECT_EQ(a.value("phase", ""), "holding");
    // Methods 35 and 37 home where the motor is: 0 here.
    const double expected = truth.at(2 + static_cast<unsigned>(i)) - methods[i].second - offset;
    EXPECT_NEAR(a["position_rad"].get<double>(), expected, 1e-4) << a.dump();
  }
  EXPECT_FALSE(st["axes"][12].value("homed", true));
  EXPECT_FALSE(st["axes"][13].value("homed", true));
  EXPECT_EQ(st["axes"][12].value("phase", ""), "holding");
  // A homed axis moves in its new coordinates: 0 is a quarter radian above the home.
  const Json m = move({{"m3", 0.0}}, {{"duration", 1.0}});
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  EXPECT_NEAR(truth_positions(14).at(4), below(home) + offset, 2e-3);
  const Json still = move({{"nolimit", 1.0}}, {{"duration", 0.5}});
  EXPECT_FALSE(still.value("ok", true)) << still.dump();
  EXPECT_THAT(output(), HasSubstr("axis 'm1': homed (method 1)"));
}

// Issue 16 item 2: a base on vcan0 (two axes) and an arm on vcan1 (one axis, node 2 like the
// base's first: another bus, another node), one jouled. A move over both buses completes on both;
// vcan1 going down in a move ends the arm's axis as a fault naming vcan1 and ramps the base down
// (stop_all_on_fault); the base moves while vcan1 is down, the arm is refused; once vcan1 is back
// the arm is reset and moves again. SDO and NMT requests name their bus where a node id is on two.
// Issue 30's drive on vcan: joule-vdrive as its vendor's EDS describes it (PP and homing only,
// every PDO mapping fixed, no current feedback), jouled in mode pp through the drive's own RPDO3
// and TPDO3. A two-axis move: both generators take their set-point at the same SYNC (each drive's
// own count, 0x2004), each ends in its planned duration, and jouled remapped nothing.
TEST_F(Jouled, pp_only_drives_with_fixed_pdos_start_together_in_one_sync) {
  const std::string eds = JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds";
  vdrive_extra = {"--sync-stepped", "--eds", eds};
  edit_config = [](std::string& yaml) {  // the drive's fixed TPDOs carry no mean current
    for (std::size_t at; (at = yaml.find("    feedback: {current_mean")) != std::string::npos;)
      yaml.erase(at, yaml.find('\n', at) - at + 1);
  };
  ASSERT_NO_FATAL_FAILURE(
      start({{"lift", 2, "pp", "    eds: " + eds + "\n"}, {"turn", 3, "pp", "    eds: " + eds + "\n"}}));
  const std::string before2 = direct_sdo("vcan0", 2, "0x2004", "u32");
  // The emulator's true copper (0x2000:01), read by joulectl's own client around the move.
  auto true_copper = [](unsigned node) { return std::stod("0" + direct_sdo("vcan0", node, "0x2000", "f64", "1")); };
  const double copper_before = true_copper(2);
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 3.0}, {"turn", -2.0}}}, {"duration", 0.5}, {"wait", true}}, 60s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  // M = copper T³ / (R (J/K)² θ²): the trapezoid's 13.5 (the optimum's is 12), by the drive's truth.
  const double true_m = (true_copper(2) - copper_before) / (1.0 * 1e-6 * 9.0 / 0.125);
  std::printf("lift: true M %.3f (the trapezoid's 13.5)\n", true_m);
  EXPECT_NEAR(true_m, 13.5, 0.135);
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_TRUE(r["measured_copper_j"].is_null()) << r.dump();  // the drive streams no current
    ASSERT_TRUE(r["drive_duration_s"].is_number()) << r.dump();
    EXPECT_GE(r["drive_duration_s"].get<double>(), 0.5 - 0.002) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), r["axis"] == "lift" ? 3.0 : -2.0, 2e-3) << r.dump();
  }
  const std::string at2 = direct_sdo("vcan0", 2, "0x2004", "u32"), at3 = direct_sdo("vcan0", 3, "0x2004", "u32");
  ASSERT_FALSE(at2.empty() || at3.empty());
  EXPECT_NE(at2, before2) << "node 2 took no set-point";
  EXPECT_EQ(at2, at3) << "the two generators started at different SYNCs";
  // The drive's fixed mapping is as it was: jouled wrote no mapping.
  EXPECT_THAT(direct_sdo("vcan0", 2, "0x1602", "u32", "2"), HasSubstr("0x607A0020"));
}

// S-curves through two PP drives' jerk-limited ramps on vcan: what each drive holds afterwards,
// read back by joulectl's own SDO client, is the record's 0x6086 = 3 and its profile jerk in every
// 0x60A4 sub-index its EDS lists; both generators take the set-point at the same SYNC (0x2004) and end in time.
TEST_F(Jouled, pp_s_curves_write_the_jerk_limited_ramp_and_start_together_in_one_sync) {
  vdrive_extra = {"--sync-stepped"};
  const std::string axis = "    profile: s-curve\n    eds: " JOULE_SOURCE_DIR "/drives/joule-vdrive.eds\n";
  ASSERT_NO_FATAL_FAILURE(start({{"lift", 2, "pp", axis}, {"turn", 3, "pp", axis}}));
  const Json m = control->call(
      {{"cmd", "move"}, {"targets", {{"lift", 3.0}, {"turn", -2.0}}}, {"duration", 0.5}, {"wait", true}}, 60s);
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  for (const auto& r : m["records"]) {
    EXPECT_EQ(r["result"], "completed") << r.dump();
    EXPECT_EQ(r["profile"], "s-curve") << r.dump();
    ASSERT_TRUE(r["drive_duration_s"].is_number()) << r.dump();
    EXPECT_GE(r["drive_duration_s"].get<double>(), 0.5 - 0.002) << r.dump();
    EXPECT_NEAR(r["final_position_rad"].get<double>(), r["axis"] == "lift" ? 3.0 : -2.0, 2e-3) << r.dump();
    const unsigned node = r["axis"] == "lift" ? 2 : 3;
    // joule-vdrive's EDS has four profile jerks: each gets the one jerk.
    const std::string jerk = std::to_string(r["drive_profile"]["profile_jerk"].get<std::uint32_t>()) + " (";
    EXPECT_EQ(direct_sdo("vcan0", node, "0x6086", "i16"), "3") << node;
    EXPECT_THAT(direct_sdo("vcan0", node, "0x60A4", "u32", "1"), ::testing::StartsWith(jerk)) << node;
    EXPECT_THAT(direct_sdo("vcan0", node, "0x60A4", "u32", "4"), ::testing::StartsWith(jerk)) << node;
  }
  const std::string at2 = direct_sdo("vcan0", 2, "0x2004", "u32"), at3 = direct_sdo("vcan0", 3, "0x2004", "u32");
  ASSERT_FALSE(at2.empty() || at3.empty());
  EXPECT_EQ(at2, at3) << "the two generators started at different SYNCs";
  // Back as trapezoids: the linear ramp again, and the copper jouled measured from the drive's
  // current against the emulator's truth, read by joulectl's own client: the trapezoid's M = 13.5.
  auto true_copper = [](unsigned node) { return std::stod("0" + direct_sdo("vcan0", node, "0x2000", "f64", "1")); };
  const double before = true_copper(2);
  const Json back = control->call({{"cmd", "move"},
                                   {"targets", {{"lift", 0.0}, {"turn", 0.0}}},
                                   {"duration", 0.5},
                                   {"profile", "trapezoid"},
                                   {"wait", true}},
                                  60s);
  ASSERT_TRUE(back.value("ok", false)) << back.dump() << output();
  const Json& lift = back["records"][0];
  ASSERT_EQ(lift["axis"], "lift");
  const double truth_j = true_copper(2) - before, scale = 1.0 * 1e-6 * 9.0 / 0.125;
  std::printf("lift, trapezoid back: M measured %.3f, true %.3f (13.5)\n",
              lift["measured_copper_j"].get<double>() / scale, truth_j / scale);
  EXPECT_NEAR(truth_j / scale, 13.5, 0.135);
  EXPECT_NEAR(lift["measured_copper_j"].get<double>(), truth_j, 0.01 * truth_j) << lift.dump();
  EXPECT_EQ(direct_sdo("vcan0", 2, "0x6086", "i16"), "0");
}

// Issue 29's shared supply on the real bus: one joule-vdrive process runs both drives on one DC
// link (--dc-link, with a brake resistor), jouled meters the supply from their summed power per
// period; the record against the link's truth (0x2006), read through jouled over SDO as a user
// would, on both drives.
TEST_F(Jouled, two_drives_on_one_dc_link_are_metered_as_one_supply_against_its_truth) {
  vdrive_extra = {"--sync-stepped", "--dc-link", "battery", "--brake-resistor"};
  edit_config = [](std::string& yaml) {
    yaml +=
        "energy: {objective: battery, motoring_efficiency: 0.9}\n"
        "dc_buses:\n  - {name: battery, brake_resistor: true}\n";
  };
  ASSERT_NO_FATAL_FAILURE(
      start({{"lift", 2, "csp", "    dc_bus: battery\n"}, {"turn", 3, "csv", "    dc_bus: battery\n"}}));
  const Json st = control->call({{"cmd", "status"}});
  ASSERT_TRUE(st.contains("dc_buses")) << st.dump();
  EXPECT_EQ(st["dc_buses"][0]["name"], "battery");
  for (const unsigned node : {2U, 3U}) {
    const Json members =
        control->call({{"cmd", "sdo-read"}, {"node", node}, {"index", "0x2006"}, {"sub", 8}, {"type", "u8"}});
    EXPECT_EQ(members.value("hex", ""), "02") << members.dump();
  }
  // The link's motoring efficiency as jouled's config has it (written on one drive: the link's).
  const Json wrote = control->call(
      {{"cmd", "sdo-write"}, {"node", 2}, {"index", "0x2006"}, {"sub", 2}, {"type", "f64"}, {"value", 0.9}});
  ASSERT_TRUE(wrote.value("ok", false)) << wrote.dump();
  EXPECT_DOUBLE_EQ(true_energy(3, 2, "0x2006"), 0.9);
  auto record_of = [&](const Json& move) { return testing::dc_bus_record_of(*control, move); };

  for (const double target : {12.0, 0.0}) {
    const double before = true_energy(2, 4, "0x2006"), burnt_before = true_energy(2, 7, "0x2006");
    const Json both = move({{"lift", target}, {"turn", -target}}, {{"duration", 0.6}});
    ASSERT_TRUE(both.value("ok", false)) << both.dump() << output();
    const Json rec = record_of(both["move"]);
    ASSERT_FALSE(rec.is_null()) << output();
    // The record closes once the supply's axes rest: the truth read after it holds the whole move
    // (and a few holding periods more, far below 1 %).
    const double true_j = true_energy(2, 4, "0x2006") - before;
    const double burnt_j = true_energy(2, 7, "0x2006") - burnt_before;
    EXPECT_NEAR(true_energy(3, 4, "0x2006") - before, true_j, 1e-3 * true_j) << "both drives are on one link";
    std::printf("to %+.0f rad: supply %.5f J true, %.5f measured, %.5f predicted; burnt %.5f J true, %.5f measured\n",
                target, true_j, rec.value("measured_battery_j", 0.0), rec.value("predicted_battery_j", 0.0), burnt_j,
                rec.value("measured_burnt_j", 0.0));
    EXPECT_EQ(rec["brake_resistor"], true) << rec.dump();
    EXPECT_NEAR(rec["measured_battery_j"].get<double>(), true_j, 0.01 * true_j) << rec.dump();
    EXPECT_NEAR(rec["predicted_battery_j"].get<double>(), true_j, 0.01 * true_j) << rec.dump();
    EXPECT_GT(burnt_j, 0.0) << "the braking went into the resistor";
    EXPECT_NEAR(rec["measured_burnt_j"].get<double>(), burnt_j, 0.01 * true_j) << rec.dump();
  }
  // And in moves.jsonl.
  std::ifstream log(dir + "/log/moves.jsonl");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_THAT(text, HasSubstr("\"record\":\"dc_bus\""));
}

TEST_F(Jouled, a_base_on_vcan0_and_an_arm_on_vcan1_move_together_and_fault_apart) {
  ASSERT_NO_FATAL_FAILURE(start_two_buses("user"));

  const Json status = control->call({{"cmd", "status"}});
  ASSERT_EQ(status["buses"].size(), 2U) << status.dump();
  EXPECT_EQ(status["buses"][1]["interface"], "vcan1");
  EXPECT_EQ(status["axes"][2]["bus"], "arm");
  EXPECT_EQ(status["axes"][2]["state"], "Operation enabled");

  // Together: the base's left wheel and the arm's shoulder in one move.
  const Json both = move({{"left", 6.0}, {"shoulder", -6.0}}, {{"duration", 1.0}});
  ASSERT_TRUE(both.value("ok", false)) << both.dump() << output();
  ASSERT_EQ(both["records"].size(), 2U);
  for (const Json& r : both["records"]) EXPECT_EQ(r["result"], "completed") << r.dump();
  // Node 2 is on both buses: an SDO request must say which.
  const Json ambiguous = control->call({{"cmd", "sdo-read"}, {"node", 2}, {"index", "0x6064"}, {"type", "i32"}});
  EXPECT_THAT(ambiguous.value("error", ""), HasSubstr("node 2 is on more than one bus")) << ambiguous.dump();
  auto position = [&](const char* bus) {
    const Json a =
        control->call({{"cmd", "sdo-read"}, {"bus", bus}, {"node", 2}, {"index", "0x6064"}, {"type", "i32"}});
    EXPECT_TRUE(a.value("ok", false)) << a.dump();
    return std::stod(a.value("value", "nan")) * 2.0 * 3.14159265358979 / 1048576.0;
  };
  EXPECT_NEAR(position("base"), 6.0, 0.01);
  EXPECT_NEAR(position("arm"), -6.0, 0.01);

  // vcan1 goes down in a move over all three: the arm faults, the base ramps down.
  control->send_raw(Json{{"id", 9},
                         {"cmd", "move"},
                         {"targets", {{"left", 30.0}, {"right", 30.0}, {"shoulder", 30.0}}},
                         {"duration", 20.0},
                         {"wait", true}}
                        .dump() +
                    "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("shoulder", 300ms));
  ASSERT_EQ(std::system("ip link set vcan1 down"), 0);
  std::optional<Json> end = final_reply(9, 30s);
  ASSERT_TRUE(end) << output();
  std::map<std::string, Json> by_axis;
  for (const Json& r : (*end)["records"]) {
    by_axis[r.value("axis", "")] = r;
    std::printf("%-8s %s (%s)\n", r.value("axis", "").c_str(), r.value("result", "").c_str(),
                r.value("reason", "").c_str());
  }
  const Json stats = control->call({{"cmd", "status"}})["stats"];
  std::printf("jouled so far: %.0f cycles, %.0f late, %.0f periods skipped, %.0f received frames dropped\n",
              stats.value("cycles", 0.0), stats.value("late_cycles", 0.0), stats.value("skipped_periods", 0.0),
              stats.value("rx_dropped", 0.0));
  EXPECT_EQ(by_axis["shoulder"]["result"], "fault") << end->dump();
  EXPECT_EQ(by_axis["shoulder"]["reason"], "vcan1 is down") << end->dump();
  for (const char* a : {"left", "right"}) {
    EXPECT_EQ(by_axis[a]["result"], "stopped") << end->dump();
    EXPECT_EQ(by_axis[a]["reason"], "an axis on another bus faulted") << end->dump();
  }
  // While vcan1 is down the base moves and the arm is refused. The arm's heartbeat is lost in
  // the base's move (its timeout, 5 s, after vcan1 went): that follows from the bus being down
  // and does not stop the base again.
  Control other(dir + "/jouled.sock");
  const Json refused = other.call({{"cmd", "move"}, {"targets", {{"shoulder", 0.0}}}, {"duration", 1.0}});
  EXPECT_THAT(refused.value("error", ""), HasSubstr("vcan1 is down")) << refused.dump();
  const Json base_alone = move({{"left", 0.0}, {"right", 0.0}}, {{"duration", 6.0}});
  EXPECT_TRUE(base_alone.value("ok", false)) << base_alone.dump() << output();
  ASSERT_EQ(std::system("ip link set vcan1 up"), 0);
  EXPECT_THAT(output(), HasSubstr("vcan1 is down: every move ended on it"));
  EXPECT_THAT(output(), HasSubstr("the other buses' axes ramp down"));
  EXPECT_TRUE(moves_again_once_up("vcan1", "shoulder")) << output();
  // Both buses' frames are in the candump trace, each line with its interface.
  std::ifstream trace(dir + "/log/bus.log");
  std::string line;
  bool seen0 = false, seen1 = false;
  while (std::getline(trace, line)) {
    seen0 = seen0 || line.find(" vcan0 ") != std::string::npos;
    seen1 = seen1 || line.find(" vcan1 ") != std::string::npos;
  }
  EXPECT_TRUE(seen0 && seen1);
}

// Both buses' SYNC from the kernel (CAN_BCM), each steered onto the one real-time grid by its own
// lane: each bus carries its SYNC, a move over both completes, and both SYNCs die with jouled.
TEST_F(Jouled, two_buses_with_the_kernels_sync_each_carry_their_sync_and_move_together) {
  ASSERT_NO_FATAL_FAILURE(start_two_buses("kernel"));
  const Json st = control->call({{"cmd", "status"}});
  ASSERT_EQ(st["buses"].size(), 2U) << st.dump();
  for (const Json& b : st["buses"]) EXPECT_EQ(b["sync"]["source"], "kernel (CAN_BCM)") << b.dump();
  const Json both = move({{"left", 6.0}, {"shoulder", -6.0}}, {{"duration", 1.0}, {"profile", "s-curve"}});
  // (On a failure, the status says how late the cycle ran: a starved jouled's heartbeat stops.)
  ASSERT_TRUE(both.value("ok", false)) << both.dump() << output() << control->call({{"cmd", "status"}}).dump();
  for (const Json& r : both["records"]) EXPECT_EQ(r["result"], "completed") << r.dump();
  // Each bus carries its own SYNC: its cycle heard its own CAN_BCM job's frames. (Counting them
  // with a candump started for a second is no instrument under CI's load in user-mode-linux: it
  // saw 27, 4 and 0 of 200.)
  const Json after = control->call({{"cmd", "status"}});
  for (const Json& b : after["buses"]) EXPECT_GT(b["sync"]["heard"].get<double>(), 50.0) << b.dump();
  daemon->signal(SIGKILL);
  daemon->wait(5s);
  daemon.reset();
  expect_no_sync_reaches({{"vcan0", 2}, {"vcan0", 3}, {"vcan1", 2}});
}

}  // namespace
}  // namespace joule::vcan
