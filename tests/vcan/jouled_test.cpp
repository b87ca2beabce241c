// SPDX-License-Identifier: Apache-2.0
// jouled end to end on real SocketCAN (jouled_fixture.hpp): moves of every kind in CSP and CSV,
// the energy estimate against the emulator's true energy, refusals, a config with a typo, a node
// that is not the configured drive, garbage on the control socket, identification and drives
// without 0x6075 or without current feedback.
#include "jouled_fixture.hpp"

namespace joule::vcan {
namespace {

class EveryKind : public Jouled, public ::testing::WithParamInterface<std::string> {};

TEST_P(EveryKind, every_kind_reaches_its_target_and_measures_its_energy_within_1_percent_of_the_emulators_truth) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2, GetParam()}}));
  std::map<std::string, double> measured;
  double target = 0;
  // The emulator's integrals (0x2000: 1 copper, 2 mechanical, 3 electrical, 4 without
  // regeneration) over SDO before and after each move, as a user would check the record.
  auto truth = [&] {
    std::array<double, 4> t{};
    for (unsigned sub = 1; sub <= 4; ++sub) t[sub - 1] = true_energy(2, sub);
    return t;
  };
  for (const char* kind : {"parabolic", "trapezoid", "quadratic-spline", "s-curve", "as-curve", "optimal"}) {
    target = target == 0 ? 12.0 : 0.0;
    const auto before = truth();
    // jouled's own account of the bus over the move: frames it could not send, periods it skipped.
    auto bus_stats = [&] { return control->call({{"cmd", "status"}})["stats"]; };
    const Json stats_before = bus_stats();
    const Json a = move({{"a", target}}, {{"duration", 0.3}, {"profile", kind}});
    const Json stats_after = bus_stats();
    auto grew = [&](const char* key) { return stats_after.value(key, 0.0) - stats_before.value(key, 0.0); };
    const auto after = truth();
    ASSERT_TRUE(a.value("ok", false)) << kind << ": " << a.dump();
    const Json& r = a["records"][0];
    for (const char* field : {"axis", "profile", "result"})
      ASSERT_TRUE(r.contains(field) && r[field].is_string()) << field;
    if (r.contains("note")) {
      EXPECT_FALSE(r["note"].get<std::string>().empty()) << "an empty note: " << r.dump();
    }
    for (const char* field :
         {"node_id", "x1", "x2", "r2", "theta_rad", "duration_s", "predicted_copper_j", "measured_copper_j",
          "measured_mechanical_j", "measured_electrical_j", "measured_electrical_noregen_j",
          "measured_copper_j_uncertainty", "measured_mechanical_j_uncertainty", "measured_electrical_j_uncertainty",
          "measured_electrical_noregen_j_uncertainty", "feedback_samples", "peak_current_a",
          "max_following_error_rad"}) {
      ASSERT_TRUE(r.contains(field) && r[field].is_number()) << field << " in " << r.dump();
    }
    const double copper = after[0] - before[0], mech = after[1] - before[1];
    const double elec = after[2] - before[2], noregen = after[3] - before[3];
    const double m_copper = r["measured_copper_j"].get<double>(), m_mech = r["measured_mechanical_j"].get<double>();
    const double m_elec = r["measured_electrical_j"].get<double>(),
                 m_noregen = r["measured_electrical_noregen_j"].get<double>();
    std::printf(
        "%s %-16s copper %.5f J (%+.2f %% ±%.2f %%), mechanical %+.2f %% of copper, electrical %+.2f %%, without "
        "regeneration %+.2f %%; predicted copper %.5f J; %d samples, %d rejected\n",
        GetParam().c_str(), kind, m_copper, (m_copper / copper - 1) * 100,
        r["measured_copper_j_uncertainty"].get<double>() / copper * 100, (m_mech - mech) / copper * 100,
        (m_elec / elec - 1) * 100, (m_noregen / noregen - 1) * 100, r["predicted_copper_j"].get<double>(),
        r.value("feedback_samples", 0), r.value("feedback_faults", 0));
    std::printf("  %d periods integrated, elapsed %.3f s\n", r.value("feedback_periods", 0), r.value("elapsed_s", 0.0));
    std::printf(
        "  jouled meanwhile: %.0f cycles, %.0f late, %.0f periods skipped, %.0f send errors, %.0f frames not "
        "sent, %.0f received frames dropped\n",
        grew("cycles"), grew("late_cycles"), grew("skipped_periods"), grew("send_errors"), grew("tx_failed"),
        grew("rx_dropped"));
    EXPECT_EQ(r["result"], "completed");
    EXPECT_NEAR(r["final_position_rad"].get<double>(), target, 2e-3) << kind;
    EXPECT_NEAR(m_copper, copper, 0.01 * copper) << kind;
    EXPECT_NEAR(m_mech, mech, 0.01 * copper) << kind;
    EXPECT_NEAR(m_elec, elec, 0.01 * std::max(std::abs(elec), copper)) << kind;
    EXPECT_NEAR(m_noregen, noregen, 0.01 * noregen) << kind;
    EXPECT_LE(std::abs(m_copper - copper), r["measured_copper_j_uncertainty"].get<double>()) << kind;
    EXPECT_LE(std::abs(m_elec - elec), r["measured_electrical_j_uncertainty"].get<double>()) << kind;
    measured[kind] = m_copper;
  }
  // The paper's ordering, measured: parabola < trapezoid (1/3) < quadratic spline (1/6).
  EXPECT_LT(measured["parabolic"], measured["trapezoid"]);
  EXPECT_LT(measured["trapezoid"], measured["quadratic-spline"]);
  EXPECT_EQ(logged_moves(), 6U);
}

INSTANTIATE_TEST_SUITE_P(CspAndCsv, EveryKind, ::testing::Values("csp", "csv"));

TEST_F(Jouled, under_a_jerk_limit_optimal_costs_less_than_the_s_curve_and_a_move_beyond_the_limits_is_refused) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  const Json limits = {{"jerk", 200000}};
  const Json s = move({{"a", 10.0}}, {{"duration", 0.3}, {"profile", "s-curve"}, {"limits", limits}});
  const Json o = move({{"a", 0.0}}, {{"duration", 0.3}, {"profile", "optimal"}, {"limits", limits}});
  ASSERT_TRUE(s.value("ok", false)) << s.dump();
  ASSERT_TRUE(o.value("ok", false)) << o.dump();
  EXPECT_LT(o["records"][0]["measured_copper_j"].get<double>(), s["records"][0]["measured_copper_j"].get<double>());
  // 100 rad in 0.1 s is far beyond 200 rad/s: refused with the shortest feasible duration.
  const std::size_t logged = logged_moves();
  const Json before = control->call({{"cmd", "status"}});
  const Json refused = move({{"a", 100.0}}, {{"duration", 0.1}});
  EXPECT_FALSE(refused.value("ok", true));
  EXPECT_THAT(refused.value("error", ""), HasSubstr("velocity"));
  EXPECT_GT(refused.value("minimum_duration_s", 0.0), 0.5);
  EXPECT_FALSE(move({{"a", 1.0}}, {{"duration", 0.3}, {"profile", "parabolic"}, {"limits", limits}}).value("ok", true));
  EXPECT_FALSE(move({{"nope", 1.0}}).value("ok", true));
  std::this_thread::sleep_for(200ms);
  const Json after = control->call({{"cmd", "status"}});
  EXPECT_EQ(after["axes"][0]["phase"], "holding");
  EXPECT_NEAR(after["axes"][0]["reference_rad"].get<double>(), before["axes"][0]["reference_rad"].get<double>(), 1e-12);
  EXPECT_EQ(logged_moves(), logged);
}

TEST_F(Jouled, a_config_with_a_typo_is_refused_with_its_line_before_the_bus_is_touched) {
  std::string text = config_text(dir, {{"a", 2}}, "{velocity: 200, acceleration: 4000}");
  const std::size_t at = text.find("heartbeat_timeout_ms");
  text.replace(at, 20, "heartbeat_timeout_sm");
  const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n');
  std::ofstream(dir + "/typo.yaml") << text;
  Subprocess p({JOULED_EXE, "--config", dir + "/typo.yaml"});
  std::string out;
  while (auto l = p.read_line(5s)) out += *l + "\n";
  EXPECT_EQ(p.wait(10s), 2);
  EXPECT_THAT(out, HasSubstr("typo.yaml:" + std::to_string(line) + ":5: unknown key"));
  EXPECT_THAT(out, HasSubstr("unknown key 'heartbeat_timeout_sm'"));
}

TEST_F(Jouled, an_endless_duration_or_an_unreachable_target_is_refused_and_nothing_moves) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  const Json endless = move({{"a", 1.0}}, {{"duration", 1e308}});
  EXPECT_FALSE(endless.value("ok", true));
  EXPECT_THAT(endless.value("error", ""), HasSubstr("above limits.max_duration_s = 300 s"));
  const Json far = move({{"a", 1e12}}, {{"duration", 1.0}});
  EXPECT_THAT(far.value("error", ""), HasSubstr("does not fit the drive's 32-bit position"));
  const Json late = move({{"a", 1.0}}, {{"duration", "auto"}, {"deadline", 1e9}});
  EXPECT_THAT(late.value("error", ""), HasSubstr("deadline"));
  const Json st = control->call({{"cmd", "status"}});
  EXPECT_EQ(st["axes"][0].value("phase", ""), "holding");  // still free for the next move
  EXPECT_EQ(logged_moves(), 0U);
  EXPECT_TRUE(move({{"a", 1.0}}, {{"duration", 0.5}}).value("ok", false));
}

// A swapped drive: the config says another product code than the node's 0x1018:2. jouled
// refuses to start and prints both values.
TEST(JouledIdentity, a_node_that_is_not_the_configured_drive_is_refused_with_both_values) {
  const std::string dir = ::testing::TempDir() + "jouled-identity";
  std::filesystem::create_directories(dir);
  Subprocess drive({JOULE_VDRIVE_EXE, "--iface", "vcan0", "--node", "2"});
  std::this_thread::sleep_for(300ms);
  std::string config = config_text(dir, {{"a", 2}}, "{velocity: 200}");
  config.replace(config.find("    heartbeat_timeout_ms"), 0,
                 "    identity: {vendor_id: 0x4A4F554C, product_code: 0x403}\n");
  std::ofstream(dir + "/joule.yaml") << config;
  Subprocess jouled({"sh", "-c", std::string("exec ") + JOULED_EXE + " --config " + dir + "/joule.yaml 2>&1"});
  std::string said;
  while (auto line = jouled.read_line(15s)) said += *line + "\n";
  EXPECT_EQ(jouled.wait(15s), 1) << said;
  EXPECT_THAT(said,
              HasSubstr("is not the drive this axis is configured for: its product code (0x1018:02) is 0x00000402, "
                        "the config says 0x00000403"));
  drive.signal(SIGTERM);
  drive.wait(5s);
}

TEST_F(Jouled, a_thousand_random_and_malformed_lines_are_answered_or_dropped_and_the_daemon_still_moves) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  const std::uint64_t seed = testing::test_seed("control_socket_garbage");
  std::mt19937_64 rng(seed);
  const std::vector<std::string> samples{"{",
                                         "}",
                                         "[]",
                                         "null",
                                         "{\"cmd\":1}",
                                         "{\"cmd\":\"move\"}",
                                         "{\"cmd\":\"move\",\"targets\":{\"a\":\"x\"}}",
                                         "{\"cmd\":\"move\",\"targets\":{\"a\":1e400}}",
                                         "{\"cmd\":\"sdo-read\",\"node\":200}",
                                         "{\"cmd\":\"nmt\",\"command\":\"explode\",\"node\":2}",
                                         "{\"cmd\":\"energy\",\"last\":-1}",
                                         "\xff\xfe\x00garbage",
                                         "{\"id\":{\"nested\":[1,2]},\"cmd\":\"nope\"}"};
  std::size_t sent = 0;
  std::string batch;
  for (int i = 0; i < 1000; ++i) {
    std::string line;
    if (rng() % 3 == 0) {
      const std::size_t n = rng() % 200;
      for (std::size_t k = 0; k < n; ++k) {
        char c = static_cast<char>(rng() % 256);
        if (c == '\n') c = ' ';
        line += c;
      }
    } else {
      line = samples[rng() % samples.size()];
    }
    batch += line + "\n";
    ++sent;
  }
  batch += std::string(70000, 'x') + "\n";  // oversized: one error, the connection lives on
  const auto t0 = std::chrono::steady_clock::now();
  control->send_raw(batch);
  std::size_t answers = 0;
  while (auto a = control->next(2s)) {
    ++answers;
    if (answers > sent) break;
  }
  std::printf("seed %llu: %zu lines, %zu answers in %.2f s\n", static_cast<unsigned long long>(seed), sent + 1, answers,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_GE(answers, sent * 9 / 10);  // blank or whitespace-only lines are dropped, all else answered
  EXPECT_LE(answers, sent + 1);
  const Json ok = move({{"a", 3.0}}, {{"duration", 0.5}});
  std::printf("move answered after %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_TRUE(ok.value("ok", false)) << ok.dump() << "\njouled said:\n" << output();
}

// The identification check on vcan, through jouled: joule-vdrive's motor (seeded random
// J, b, τc and a constant load τL, as joule-vdrive's own config sets them; the current quantised
// per mille of rated) is not what jouled's config says; `identify` finds it, J within 2 %, the
// others within 5 % or two standard errors (or the current's resolution).
TEST_F(Jouled, identify_finds_the_emulated_motors_inertia_friction_and_load) {
  const std::uint64_t seed = joule::testing::test_seed("vcan_identify");
  std::mt19937_64 rng(seed);
  const double inertia = joule::testing::log_uniform(rng, 2e-5, 1e-3);
  const double viscous = joule::testing::uniform(rng, 0.0, 1e-3);
  const double coulomb = joule::testing::uniform(rng, 0.0, 0.05);
  const double load = joule::testing::uniform(rng, -0.05, 0.05);
  std::ofstream(dir + "/drives.yaml") << "drives:\n  - node: 2\n    encoder: 1048576\n    rated_current: 3.0\n"
                                      << "    motor: {inertia: " << inertia
                                      << ", resistance: 1.0, torque_constant: 0.1, "
                                      << "viscous: " << viscous << ", coulomb: " << coulomb << ", load: " << load
                                      << ", current_limit: 9}\n";
  vdrive_extra = {"--sync-stepped", "--config", dir + "/drives.yaml"};
  drives_from_config = true;
  // Limits the integrator would set for this motor: a third of the current limit for acceleration.
  const double acceleration = 0.3 * 0.9 / inertia;
  ASSERT_NO_FATAL_FAILURE(
      start({{"a", 2}}, "{velocity: 60, acceleration: " + std::to_string(acceleration) + ", current: 9}"));
  SCOPED_TRACE(::testing::Message() << "seed " << seed << ": J " << inertia << " b " << viscous << " tc " << coulomb
                                    << " tl " << load);
  const Json fit = control->call({{"cmd", "identify"}, {"axis", "a"}, {"travel_rad", 3.0}}, 120s);
  std::printf("truth: J %.6g b %.6g tc %.6g tl %.6g\nidentified: %s\n", inertia, viscous, coulomb, load,
              fit.dump().c_str());
  ASSERT_TRUE(fit.contains("inertia_kg_m2")) << fit.dump() << output();
  EXPECT_TRUE(fit.value("ok", false)) << fit.dump();
  EXPECT_FALSE(fit.contains("problem")) << fit.dump();
  EXPECT_NEAR(fit["inertia_kg_m2"].get<double>(), inertia, 0.02 * inertia);
  const double resolution = 0.1 * 3.0 / 1000;  // N·m per per-mille step of the current
  auto within = [](double got, double want, double stderr_, double floor) {
    return std::abs(got - want) <= std::max({0.05 * std::abs(want), 2 * stderr_, floor});
  };
  EXPECT_TRUE(within(fit["viscous_nm_s_rad"].get<double>(), viscous, fit["viscous_nm_s_rad_stderr"].get<double>(),
                     resolution / fit["max_speed_rad_s"].get<double>()));
  EXPECT_TRUE(within(fit["coulomb_nm"].get<double>(), coulomb, fit["coulomb_nm_stderr"].get<double>(), resolution));
  EXPECT_TRUE(within(fit["load_nm"].get<double>(), load, fit["load_nm_stderr"].get<double>(), resolution));
}

// A drive that offers less, as a widely used open-source mock drive does: no motor rated current
// 0x6075 and a statusword of 0 until the first controlword. jouled takes the rated current from
// the config, says so, enables it and moves it, the energy measured as for any drive.
TEST_F(Jouled, a_drive_without_0x6075_and_a_silent_statusword_is_enabled_and_moved) {
  std::ofstream(dir + "/drives.yaml") << "drives:\n  - {node: 2, encoder: 1048576, hide: [0x6075], "
                                         "statusword_after_controlword: true}\n";
  vdrive_extra = {"--sync-stepped", "--config", dir + "/drives.yaml"};
  drives_from_config = true;
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  EXPECT_THAT(output(), HasSubstr("the drive has no motor rated current (0x6075): motor.rated_current 3"));
  const double before = true_copper(2);
  const Json m = move({{"a", 3.0}}, {{"duration", 0.5}});
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  const double truth = true_copper(2) - before;
  EXPECT_NEAR(m["records"][0]["measured_copper_j"].get<double>(), truth, 0.02 * truth) << m.dump();
}

// The drive an integrator tried (a widely used open-source mock drive): no 0x6075-0x6078 and a
// statusword of 0 until the first controlword. jouled enables and moves it, says at start-up
// that its energy is not measured, and logs its moves with measured_* null and the reason.
TEST_F(Jouled, a_drive_with_neither_current_nor_torque_is_moved_and_its_energy_marked_unavailable) {
  std::ofstream(dir + "/drives.yaml") << "drives:\n  - {node: 2, encoder: 1048576, hide: [0x6075, 0x6076, 0x6077, "
                                         "0x6078], statusword_after_controlword: true}\n";
  vdrive_extra = {"--sync-stepped", "--config", dir + "/drives.yaml"};
  drives_from_config = true;
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  EXPECT_THAT(output(), HasSubstr("neither current (0x6078) nor torque (0x6077) actual value: it moves"));
  const Json m = move({{"a", 3.0}}, {{"duration", 0.5}});
  ASSERT_TRUE(m.value("ok", false)) << m.dump() << output();
  const Json& r = m["records"][0];
  EXPECT_EQ(r["result"], "completed") << r.dump();
  EXPECT_NEAR(r["final_position_rad"].get<double>(), 3.0, 2e-3) << r.dump();
  EXPECT_TRUE(r["measured_copper_j"].is_null()) << r.dump();
  EXPECT_TRUE(r["measured_electrical_j"].is_null()) << r.dump();
  EXPECT_THAT(r.value("measured_energy_unavailable", ""), HasSubstr("neither current (0x6078) nor torque"));
  EXPECT_GT(r["predicted_copper_j"].get<double>(), 0.0) << r.dump();
}

// A vertical axis: a constant load of 0.05 N·m on J = 1e-4 kg·m² (500 rad/s² if nothing holds it)
// on three drives with their own clocks and a spring-applied brake (closed without power, in
// 30 ms). Node 2's brake is jouled's to switch (0x60FE; the drive powers off at once), node 3's
// the drive's (it holds the motor 150 ms while the brake closes); node 4 powers off at once and
// its axis has no brake in joule.yaml, so nothing holds the load while the brake closes. Through
// a disable and jouled's SIGTERM axes a and b stay where they were (the emulator's own position,
// read through its energy file) while c sags: the check can fail. Moves wait for the release.

}  // namespace
}  // namespace joule::vcan
