// SPDX-License-Identifier: Apache-2.0
// jouled's faults on real SocketCAN (jouled_fixture.hpp): a drive fault in a two-axis move, a lost
// heartbeat, SIGTERM and kill -9 in a move, the kernel's SYNC and another producer, the interface
// going down, another master, a rebooted drive and garbage on the drive's TPDO id.
#include "jouled_fixture.hpp"

namespace joule::vcan {
namespace {

TEST_F(Jouled, a_drive_fault_in_a_two_axis_move_ramps_the_other_axis_down_and_fault_reset_recovers) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}, {"b", 3, "csv"}}));
  control->send_raw(
      Json{{"id", 99}, {"cmd", "move"}, {"targets", {{"a", 20.0}, {"b", -20.0}}}, {"duration", 10.0}, {"wait", true}}
          .dump() +
      "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 200ms));
  Control other(dir + "/jouled.sock");  // a second client at the same time
  EXPECT_TRUE(other
                  .call({{"cmd", "sdo-write"},
                         {"node", 2},
                         {"index", "0x2100"},
                         {"sub", 3},
                         {"type", "u16"},
                         {"value", "0x5530"}})
                  .value("ok", false));
  std::optional<Json> end = final_reply(99, 20s);
  ASSERT_TRUE(end) << output();
  EXPECT_FALSE(end->value("ok", true));
  std::map<std::string, Json> by_axis;
  for (const Json& r : (*end)["records"]) by_axis[r["axis"]] = r;
  EXPECT_EQ(by_axis["a"]["result"], "fault");
  EXPECT_EQ(by_axis["a"]["emcy_code"], "0x5530");
  EXPECT_EQ(by_axis["b"]["result"], "stopped");
  EXPECT_EQ(by_axis["b"]["reason"], "another axis faulted");
  EXPECT_FALSE(move({{"a", 0.0}}, {{"duration", 1.0}}).value("ok", true));  // refused while in fault
  EXPECT_TRUE(control->call({{"cmd", "fault-reset"}, {"axes", {"a"}}}).value("ok", false));
  const Json again = move({{"a", 0.0}, {"b", 0.0}}, {{"duration", 1.0}});
  EXPECT_TRUE(again.value("ok", false)) << again.dump();
}

TEST_F(Jouled, a_lost_heartbeat_marks_the_axis_lost_and_refuses_moves_until_it_returns) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}, {"b", 3}}));
  ASSERT_TRUE(
      control->call({{"cmd", "sdo-write"}, {"node", 3}, {"index", "0x2100"}, {"sub", 1}, {"type", "u8"}, {"value", 0}})
          .value("ok", false));
  bool lost = false;
  for (int i = 0; i < 80 && !lost; ++i) {
    std::this_thread::sleep_for(50ms);
    lost = control->call({{"cmd", "status"}})["axes"][1].value("lost", false);
  }
  ASSERT_TRUE(lost) << output();
  const Json refused = move({{"b", 1.0}}, {{"duration", 0.5}});
  EXPECT_FALSE(refused.value("ok", true));
  EXPECT_THAT(refused.value("error", ""), HasSubstr("lost"));
  ASSERT_TRUE(
      control->call({{"cmd", "sdo-write"}, {"node", 3}, {"index", "0x2100"}, {"sub", 1}, {"type", "u8"}, {"value", 1}})
          .value("ok", false));
  for (int i = 0; i < 80 && lost; ++i) {
    std::this_thread::sleep_for(50ms);
    lost = control->call({{"cmd", "status"}})["axes"][1].value("lost", false);
  }
  EXPECT_FALSE(lost);
  EXPECT_TRUE(move({{"b", 1.0}}, {{"duration", 0.5}}).value("ok", false));
}

TEST_F(Jouled, sigterm_in_the_middle_of_a_move_ramps_down_logs_it_stopped_and_exits_0_with_the_notify_protocol) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  EXPECT_TRUE(notify->until("WATCHDOG=1", 3s)) << notify->all;
  control->send_raw(Json{{"id", 7}, {"cmd", "move"}, {"targets", {{"a", 40.0}}}, {"duration", 10.0}}.dump() + "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move_past("a", 1.5));
  daemon->signal(SIGTERM);
  EXPECT_TRUE(notify->until("STOPPING=1", 5s));
  EXPECT_EQ(daemon->wait(15s), 0) << output();
  daemon.reset();
  std::ifstream in(dir + "/log/moves.jsonl");
  std::string line;
  std::getline(in, line);
  const Json r = Json::parse(line);
  EXPECT_EQ(r["result"], "stopped");
  EXPECT_EQ(r["reason"], "daemon shutting down");
  EXPECT_LT(r["final_position_rad"].get<double>(), 40.0);
  EXPECT_GT(r["final_position_rad"].get<double>(), 1.0);
  // The bus trace is candump -L: the SYNCs are there.
  std::ifstream bus(dir + "/log/bus.log");
  std::stringstream s;
  s << bus.rdbuf();
  EXPECT_THAT(s.str(), HasSubstr(" vcan0 080#"));
}

// The issue's case 3: kill -9 jouled in the middle of a move. The drive runs on its own clock
// (--real-time), consumes jouled's heartbeat (0x1016, set up by jouled: 3 x 500 ms here) and quick
// stops itself (0x6007 = 3) once it is gone. Read back over the bus by joulectl's direct mode.
TEST_F(Jouled, kill_9_in_a_move_and_the_drive_stops_itself_when_the_master_heartbeat_is_lost) {
  vdrive_extra = {"--real-time"};  // a real drive: it keeps going without SYNC, until its own reaction
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2, "csv"}}));
  // joulectl's own CANopen client; in user-mode-linux a process may start late for its
  // timeout, so an unanswered read is tried again (three times at most).
  auto direct = [](const std::string& index, const char* type) { return direct_sdo("vcan0", 2, index, type); };
  EXPECT_EQ(direct("0x6007", "i16"), "3");  // jouled configured the reaction: quick stop
  control->send_raw(Json{{"id", 7}, {"cmd", "move"}, {"targets", {{"a", 40.0}}}, {"duration", 20.0}}.dump() + "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 500ms));
  daemon->signal(SIGKILL);
  daemon->wait(5s);
  daemon.reset();
  // Moving when jouled died; then the drive's own reaction brings it to rest.
  bool stopped = false;
  std::string sw, v;
  for (int i = 0; i < 40 && !stopped; ++i) {
    std::this_thread::sleep_for(250ms);
    v = direct("0x606C", "i32");
    sw = direct("0x6041", "u16");
    // Below 20 000 inc/s (0.12 rad/s, a twentieth of the move's speed): at rest, or nearly (a drive
    // that disabled itself after its quick stop may creep a little on, with nothing to hold it).
    stopped = !v.empty() && std::abs(std::stod(v)) < 20000;
  }
  EXPECT_TRUE(stopped) << "velocity " << v << " inc/s, statusword " << sw;
  // Quick stop active (0x07 in bits 0-3 and 5, bit 5 low) or already disabled by it.
  const unsigned word = sw.empty() ? 0xFFFF : static_cast<unsigned>(std::stoul(sw, nullptr, 0));
  EXPECT_TRUE((word & 0x6F) == 0x07 || (word & 0x4F) == 0x40) << "statusword " << sw;
}

// SYNC from the kernel (CAN_BCM): status says so, the SYNC comes at its rate while the cycle
// runs between SYNCs and a move completes, a burst of another producer's SYNCs on the bus
// ends a move, and the SYNC stops the moment jouled dies (the kernel deletes the
// job with its socket). Timing is measured by scripts/measure-sync, never asserted here.
TEST_F(Jouled, with_the_kernels_sync_moves_complete_another_producer_is_caught_and_the_sync_dies_with_jouled) {
  sync = "kernel";
  // The kernel's SYNC goes on while user-mode-linux starves jouled and the SYNC-stepped emulator:
  // the axis may need longer than the default 0.5 s after T to settle on its target.
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2, "csv", "    settle_timeout_ms: 5000\n"}}));
  const Json st = control->call({{"cmd", "status"}});
  ASSERT_EQ(st["sync"]["source"], "kernel (CAN_BCM)") << st.dump();
  // The drive counts the SYNCs it receives (0x2002): they come (more than 50, waited for within
  // 10 s rather than for a fixed time), at no more than the period's rate.
  // (The clock starts before the first read and stops after the last: the drive's counts are
  // taken somewhere inside, so the span between them is no longer than the one measured.)
  const auto from = std::chrono::steady_clock::now();
  const std::string before = direct_sdo("vcan0", 2, "0x2002", "u32");
  ASSERT_FALSE(before.empty());
  double syncs = 0.0;
  while (syncs <= 50.0 && std::chrono::steady_clock::now() - from < 10s) {
    const std::string after = direct_sdo("vcan0", 2, "0x2002", "u32");
    ASSERT_FALSE(after.empty());
    syncs = std::stod(after) - std::stod(before);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - from).count();
  EXPECT_GT(syncs, 50.0) << "a 2 ms SYNC for " << seconds << " s";
  EXPECT_LT(syncs, seconds / 0.002 * 1.1 + 20);
  // (2 s: a loaded user-mode-linux starves the SYNC-stepped emulator, and a fast move then ends
  // its settling time before the drive is back on its target.)
  const Json a = move({{"a", 6.0}}, {{"duration", 2.0}, {"profile", "s-curve"}});
  ASSERT_TRUE(a.value("ok", false)) << a.dump();
  EXPECT_EQ(a["records"][0]["result"], "completed") << a.dump();
  EXPECT_TRUE(a["records"][0]["settled"].get<bool>()) << a.dump();
  EXPECT_NEAR(a["records"][0]["final_position_rad"].get<double>(), 6.0, 2e-3) << a.dump();
  EXPECT_GT(control->call({{"cmd", "status"}})["sync"]["heard"].get<double>(), 100.0);  // 2 s of them at least

  control->send_raw(
      Json{{"id", 8}, {"cmd", "move"}, {"targets", {{"a", 0.0}}}, {"duration", 20.0}, {"wait", true}}.dump() + "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("a"));
  // A burst: in user-mode-linux a paced producer's gaps stretch to the kernel's SYNC period, and
  // a foreign SYNC is told by the SYNCs coming faster than jouled's own.
  ASSERT_EQ(testing::run({"cangen", "vcan0", "-I", "080", "-L", "0", "-g", "0", "-i", "-n", "100"}), 0);
  std::optional<Json> end = final_reply(8, 30s);
  ASSERT_TRUE(end) << output();
  EXPECT_EQ((*end)["records"][0]["result"], "fault") << end->dump();
  EXPECT_EQ((*end)["records"][0]["reason"], "another master on the bus") << end->dump();

  daemon->signal(SIGKILL);
  daemon->wait(5s);
  daemon.reset();
  expect_no_sync_reaches({{"vcan0", 2}});
}

// The issue's case 6: `ip link set vcan0 down` in a move, until the move has ended and a move was refused. The move
// ends as a fault whose reason names the interface, the log says so and when it returns, moves are refused while it is
// down, and after a fault reset the axis moves again.
TEST_F(Jouled, the_interface_going_down_in_a_move_is_named_in_the_record_and_the_log) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  control->send_raw(
      Json{{"id", 7}, {"cmd", "move"}, {"targets", {{"a", 30.0}}}, {"duration", 20.0}, {"wait", true}}.dump() + "\n");
  // Down once the move runs (a loaded user-mode-linux may take its time to accept it, and to run
  // `ip`: the move lasts long enough that the fault lands in it).
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 300ms));
  ASSERT_EQ(std::system("ip link set vcan0 down"), 0);
  std::optional<Json> end = final_reply(7, 30s);
  Control other(dir + "/jouled.sock");  // while it is down
  const Json refused = other.call({{"cmd", "move"}, {"targets", {{"a", 0.0}}}, {"duration", 1.0}});
  ASSERT_EQ(std::system("ip link set vcan0 up"), 0);
  ASSERT_TRUE(end) << output();
  const Json& r = (*end)["records"][0];
  EXPECT_EQ(r["result"], "fault") << r.dump();
  EXPECT_EQ(r["reason"], "vcan0 is down") << r.dump();
  EXPECT_FALSE(refused.value("ok", true));
  EXPECT_THAT(refused.value("error", ""), HasSubstr("vcan0 is down")) << refused.dump();
  EXPECT_THAT(output(), HasSubstr("vcan0 is down: every move ended"));
  EXPECT_TRUE(moves_again_once_up("vcan0", "a")) << output();
}

// The issue's case 4: a second master. Another jouled (its own socket) on the same bus listens
// first, hears the SYNC and refuses to start, leaving the first one's move alone; a foreign
// SYNC (cansend) in a move ramps the axis down with the reason named.
TEST_F(Jouled, another_master_is_refused_at_start_and_a_foreign_sync_stops_the_move) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  control->send_raw(
      Json{{"id", 7}, {"cmd", "move"}, {"targets", {{"a", 20.0}}}, {"duration", 2.0}, {"wait", true}}.dump() + "\n");
  const std::string second = dir + "/second";
  std::filesystem::create_directories(second);
  std::ofstream(second + "/joule.yaml") << config_text(second, {{"a", 2}}, "{velocity: 200}");
  Subprocess other({"sh", "-c", std::string("exec ") + JOULED_EXE + " --config " + second + "/joule.yaml 2>&1"});
  std::string said;  // all it says until it ends (a loaded user-mode-linux has taken more than 10 s to start it)
  const auto said_by = std::chrono::steady_clock::now() + 60s;
  while (std::chrono::steady_clock::now() < said_by) {
    const auto line = other.read_line(1s);
    if (line) said += *line + "\n";
    if (!line && other.exited()) break;
    if (!line) std::this_thread::sleep_for(10ms);
  }
  EXPECT_EQ(other.wait(30s), 1) << said;
  EXPECT_THAT(said, HasSubstr("another master is on vcan0: it sent a SYNC (COB-ID 0x080)"));
  std::optional<Json> end = final_reply(7, 10s);
  ASSERT_TRUE(end) << output();
  EXPECT_EQ((*end)["records"][0]["result"], "completed") << end->dump();  // the second jouled sent nothing
  // A SYNC jouled did not send, in the middle of a move.
  control->send_raw(
      Json{{"id", 8}, {"cmd", "move"}, {"targets", {{"a", 0.0}}}, {"duration", 20.0}, {"wait", true}}.dump() + "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 200ms));
  ASSERT_EQ(std::system("cansend vcan0 080#"), 0);
  end = final_reply(8, 30s);
  ASSERT_TRUE(end) << output();
  EXPECT_EQ((*end)["records"][0]["result"], "fault") << end->dump();
  EXPECT_EQ((*end)["records"][0]["reason"], "another master on the bus") << end->dump();
  EXPECT_THAT(output(), HasSubstr("another master on vcan0: a SYNC (COB-ID 0x080)"));
}

// The issue's case 2: the drive reboots (its process killed and started again: a power cycle).
// jouled configures it again, enables it only on a statusword from after the reboot, says so,
// reports the position's jump, and moves it again.
TEST_F(Jouled, a_rebooted_drive_is_configured_and_enabled_again_and_its_position_jump_reported) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  ASSERT_TRUE(move({{"a", 4.0}}, {{"duration", 0.5}}).value("ok", false));
  vdrive->signal(SIGKILL);
  vdrive->wait(5s);
  std::this_thread::sleep_for(500ms);
  std::vector<std::string> v;
  if (::geteuid() == 0) v = {"chrt", "-f", "70"};  // as start() runs it: hardware with its own clock
  for (const char* a : {JOULE_VDRIVE_EXE, "--iface", "vcan0", "--encoder", "1048576", "--node", "2", "--sync-stepped"})
    v.push_back(a);
  vdrive = std::make_unique<Subprocess>(v);
  // The reconfiguration runs on its own thread and socket: a client's SDO request for the node
  // meanwhile waits for it, then gets its answer (none is lost to the setup's traffic).
  for (int i = 0; i < 100 && output().find("booted again") == std::string::npos; ++i) std::this_thread::sleep_for(50ms);
  control->send_raw(
      Json{{"id", 41}, {"cmd", "sdo-read"}, {"node", 2}, {"index", "0x1018"}, {"sub", 1}, {"type", "u32"}}.dump() +
      "\n");
  const std::optional<Json> identity = final_reply(41, 20s);
  ASSERT_TRUE(identity) << output();
  EXPECT_TRUE(identity->value("ok", false)) << identity->dump();
  bool enabled = false;
  Json st;
  for (int i = 0; i < 100 && !enabled; ++i) {
    std::this_thread::sleep_for(100ms);
    st = control->call({{"cmd", "status"}});
    const Json& a = st["axes"][0];
    enabled =
        a.value("state", "") == "Operation enabled" && a.value("enable", "") == "enabled" && !a.value("lost", true);
  }
  EXPECT_TRUE(enabled) << st.dump() << "\n" << output();
  EXPECT_THAT(output(), HasSubstr("booted again"));
  EXPECT_THAT(output(), ::testing::ContainsRegex("position changed from (4|3.9999[0-9]*) to 0 rad"));
  // An incremental encoder counts from a new origin: no move until a person confirms it.
  const Json refused = move({{"a", 1.0}}, {{"duration", 0.5}});
  EXPECT_THAT(refused.value("error", ""), HasSubstr("counts from a new origin")) << refused.dump();
  EXPECT_TRUE(control->call({{"cmd", "confirm-position"}, {"axes", {"a"}}}).value("ok", false));
  std::this_thread::sleep_for(50ms);
  const Json m = move({{"a", 1.0}}, {{"duration", 0.5}});
  EXPECT_TRUE(m.value("ok", false)) << m.dump();
  EXPECT_NEAR(m["records"][0]["final_position_rad"].get<double>(), 1.0, 2e-3);
}

// The issue's case 1: random frames on the drive's TPDO id during a move (cangen). jouled drops
// them, ramps the axis down, never commands a target outside the move (its own candump trace of
// the bus is read back), counts them in the record, and limits its log lines about them.
TEST_F(Jouled, garbage_on_the_drives_tpdo_id_is_rejected_and_never_becomes_a_target) {
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2}}));
  control->send_raw(
      Json{{"id", 7}, {"cmd", "move"}, {"targets", {{"a", 12.0}}}, {"duration", 20.0}, {"wait", true}}.dump() + "\n");
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 200ms));  // long enough for a late `cangen` to land in it
  const auto flood_start = std::chrono::steady_clock::now();
  ASSERT_EQ(std::system("cangen vcan0 -g 0 -I 182 -L 8 -D r -n 20000"), 0);
  std::optional<Json> end = final_reply(7, 30s);
  ASSERT_TRUE(end) << output();
  const Json& r = (*end)["records"][0];
  EXPECT_EQ(r["result"], "fault") << r.dump();
  // More TPDOs than SYNCs: another node sends on the drive's COB-ID; the drive quick-stops. (On a
  // loaded machine jouled itself may be starved in the flood for longer than its window: the
  // drive's next real sample is then a jump of an enabled drive, a fault of its own; the
  // second source is named in the log either way.)
  EXPECT_THAT(r.value("reason", ""),
              ::testing::AnyOf("two nodes answer on the drive's COB-ID", "the position of an enabled drive jumped"))
      << r.dump();
  EXPECT_THAT(output(), HasSubstr("two nodes answer as node 2 (COB-ID 0x182)"));
  EXPECT_GT(r["feedback_faults"].get<int>(), 0);
  EXPECT_LT(r["final_position_rad"].get<double>(), 12.5);
  daemon->signal(SIGTERM);
  EXPECT_EQ(daemon->wait(15s), 0);
  daemon.reset();
  const auto windows = 1 + static_cast<std::size_t>((std::chrono::steady_clock::now() - flood_start) / 10s);
  // Every target jouled sent (RPDO 1 of node 2: controlword, then the target in increments).
  std::ifstream bus(dir + "/log/bus.log");
  std::string line;
  std::size_t rpdos = 0;
  double lo = 1e300, hi = -1e300;
  while (std::getline(bus, line)) {
    const auto at = line.find(" 202#");
    if (at == std::string::npos || line.size() < at + 17) continue;
    const std::string data = line.substr(at + 5);
    std::uint32_t t = 0;
    for (int k = 3; k >= 0; --k)
      t = t << 8 |
          static_cast<std::uint32_t>(std::stoul(data.substr(4 + 2 * static_cast<std::size_t>(k), 2), nullptr, 16));
    const double rad = static_cast<std::int32_t>(t) / (1048576.0 / (2 * 3.141592653589793));
    lo = std::min(lo, rad);
    hi = std::max(hi, rad);
    ++rpdos;
  }
  EXPECT_GT(rpdos, 100U);
  EXPECT_GE(lo, -0.01);
  EXPECT_LE(hi, 12.01) << "a target beyond the move";
  // 20 000 bad frames, a handful of log lines.
  std::size_t lines = 0;
  std::istringstream log(output());
  while (std::getline(log, line)) lines += line.find("feedback rejected") != std::string::npos;
  EXPECT_LE(lines, 5 * windows) << output();  // at most 5 per 10 s, however slow this machine is
}

// The issue's case 5: durations and targets a client may send are bounded, and refused with why.

}  // namespace
}  // namespace joule::vcan
