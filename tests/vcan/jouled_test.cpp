// jouled end to end on real SocketCAN: joule-vdrive drives, the daemon with a YAML config, its
// control socket (as joulectl speaks it) and a real systemd notify socket. Moves of every kind
// in CSP and CSV, the energy estimate against the emulator's true energy, refusals, faults,
// lost heartbeats, SIGTERM in the middle of a move, and garbage on the control socket.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "control_client.hpp"
#include "seed.hpp"
#include "subprocess.hpp"

namespace joule {
namespace {

using namespace std::chrono_literals;
using testing::Control;
using ::testing::HasSubstr;
using testing::Subprocess;
using Json = nlohmann::json;

struct AxisSpec {
  std::string name;
  unsigned node;
  std::string mode = "csp";
  std::string extra = "";  // more of the axis's YAML, each line indented by four spaces
};

// An SDO upload straight from a drive over the bus (joulectl's direct mode, no jouled needed):
// its value as joulectl prints it, empty when the drive did not answer in three tries.
std::string direct_sdo(const std::string& iface, unsigned node, const std::string& index, const char* type) {
  std::string out;
  // Where we may, above jouled's real-time priority (50) and below the emulator's (70): with a
  // kernel SYNC both run every period, and a loaded user-mode-linux left a plain process no time.
  std::vector<std::string> argv;
  if (::geteuid() == 0) argv = {"chrt", "-f", "60"};
  for (const std::string& a :
       {std::string(JOULECTL_EXE), std::string("--iface"), iface, std::string("--timeout"), std::string("2000"),
        std::string("sdo"), std::string("read"), std::to_string(node), index, std::string("0"), std::string(type)})
    argv.push_back(a);
  for (int attempt = 0; attempt < 5 && out.empty(); ++attempt) {
    Subprocess p(argv);
    while (auto line = p.read_line(5s)) out += *line;
    p.wait(5s);
  }
  return out;
}

// After jouled died: no SYNC reaches these drives any more, judged by the drives themselves
// (joule-vdrive counts the SYNCs it receives in 0x2002): a candump started under user-mode-linux's
// load is no instrument for "none" (it saw 27, 4 and 0 of 200).
void expect_no_sync_reaches(const std::vector<std::pair<std::string, unsigned>>& drives) {
  std::vector<std::string> before;
  for (const auto& [iface, node] : drives) before.push_back(direct_sdo(iface, node, "0x2002", "u32"));
  std::this_thread::sleep_for(500ms);
  for (std::size_t i = 0; i < drives.size(); ++i) {
    const std::string after = direct_sdo(drives[i].first, drives[i].second, "0x2002", "u32");
    ASSERT_FALSE(before[i].empty() || after.empty()) << drives[i].first << " node " << drives[i].second;
    EXPECT_EQ(after, before[i]) << "SYNCs still reach node " << drives[i].second << " on " << drives[i].first
                                << " after jouled died";
  }
}

// sync: user unless a test asks for the kernel's: in user-mode-linux the cycle often wakes more
// than a period late, and with a kernel SYNC the SYNC-stepped emulator would then miss setpoints.
std::string config_text(const std::string& dir, const std::vector<AxisSpec>& axes, const std::string& limits,
                        const std::string& sync = "user", const std::string& period_ms = "2") {
  // A loaded host can starve the SYNC-stepped emulator in user-mode-linux for tens of ms; its
  // feedback then lags the reference and the default 0.5 rad following-error check would fault a
  // healthy move. The check itself is tested SYNC by SYNC in the cycle's unit tests.
  std::string lim = limits;
  if (lim.find("following_error") == std::string::npos && lim.size() > 1)
    lim.insert(lim.size() - 1, ", following_error: 5");
  std::ostringstream y;
  y << "bus: {interface: vcan0, bitrate: 1000000, sync_period_ms: "
    << period_ms
    // jouled's heartbeat every 500 ms: the drives give it 1.5 s (0x1016) before they stop themselves.
    << ", boot_timeout_ms: 3000, sdo_timeout_ms: 1500, master_heartbeat_ms: 500, sync: " << sync << "}\n"
    << "axes:\n";
  for (const auto& a : axes) {
    y << "  - name: " << a.name << "\n    node: " << a.node << "\n    mode: " << a.mode
      << "\n    encoder_increments: 1048576\n"
      << "    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, standby_power: 0.5}\n"
      << "    limits: "
      << lim
      // ... and its heartbeat and TPDOs with it, for up to two seconds (the tests of a lost
      // heartbeat or feedback wait for its event; the cycle's unit tests time them SYNC by SYNC).
      << "\n    heartbeat_timeout_ms: 2000\n"
      << "    feedback_timeout_ms: 2000\n"
      << "    feedback: {current_mean: \"0x2010:00\", current_delay_us: 31.25}\n"
      << a.extra;
  }
  y << "control: {socket: " << dir << "/jouled.sock, mode: \"0660\", group: root}\n"
    << "log: {directory: " << dir << "/log, trace_candump: true}\n"
    << "realtime: {priority: 50}\n";
  return y.str();
}

// A datagram socket standing in for systemd's NOTIFY_SOCKET.
class NotifySocket {
 public:
  explicit NotifySocket(std::string path) : path_(std::move(path)) {
    ::unlink(path_.c_str());
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path_.c_str());
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  }
  ~NotifySocket() {
    ::close(fd_);
    ::unlink(path_.c_str());
  }
  // Messages until one contains `what`, or nothing within `timeout`.
  std::optional<std::string> until(const std::string& what, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char b[4096];
      const ssize_t n = ::recv(fd_, b, sizeof b, 0);
      if (n <= 0) continue;
      std::string m(b, static_cast<std::size_t>(n));
      all += m + "\n";
      if (m.find(what) != std::string::npos) return m;
    }
    return std::nullopt;
  }
  std::string all;

 private:
  std::string path_;
  int fd_ = -1;
};

class Jouled : public ::testing::Test {
 protected:
  std::string dir;
  std::unique_ptr<Subprocess> vdrive, vdrive1, daemon;  // vdrive1: the drives on vcan1
  std::unique_ptr<NotifySocket> notify;
  std::unique_ptr<Control> control;

  void SetUp() override {
    static int count = 0;  // short: a Unix socket path has at most 107 characters
    dir = ::testing::TempDir() + "jouled-" + std::to_string(::getpid()) + "-" + std::to_string(++count);
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
  }
  void TearDown() override {
    control.reset();
    if (daemon) {
      const auto t0 = std::chrono::steady_clock::now();
      daemon->signal(SIGTERM);
      const int status = daemon->wait(15s);
      EXPECT_EQ(status, 0) << "jouled did not stop cleanly on SIGTERM:\n" << output();
      std::printf("jouled stopped in %.2f s, %zu bytes of log\n",
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), output().size());
    }
    for (auto* v : {&vdrive, &vdrive1}) {
      if (!*v) continue;
      (*v)->signal(SIGTERM);
      (*v)->wait(5s);
    }
  }

  // More joule-vdrive options. By default it steps its physics per SYNC (--sync-stepped): in
  // user-mode-linux jouled's SYNC comes as late as its cycle, and a drive on its own clock would
  // see that as ragged setpoints. --real-time is what a real drive does.
  std::vector<std::string> vdrive_extra{"--sync-stepped"};
  bool drives_from_config = false;  // joule-vdrive's drives come from a --config file in vdrive_extra
  std::string sync = "user";        // bus.sync
  std::string sync_period_ms = "2";
  // Waits until jouled's status shows `axis` moving, on a connection of its own (the test's
  // client may be waiting for the move's answer), then `into` more: what the test does next lands
  // in the move however long a loaded user-mode-linux takes to start it. Bounded: 10 s.
  void into_the_move(const std::string& axis, std::chrono::milliseconds into = 100ms) {
    Control poll(dir + "/jouled.sock");
    const auto until = std::chrono::steady_clock::now() + 10s;
    for (bool moving = false; !moving; std::this_thread::sleep_for(10ms)) {
      const Json st = poll.call({{"cmd", "status"}});
      for (const Json& a : st.value("axes", Json::array()))
        moving = moving || (a.value("axis", "") == axis && a.value("phase", "") == "moving");
      ASSERT_LT(std::chrono::steady_clock::now(), until) << "axis " << axis << " never moved: " << output();
    }
    std::this_thread::sleep_for(into);
  }
  // The final answer (not the "accepted" one) to a request sent with send_raw and this id.
  std::optional<Json> final_reply(int id, std::chrono::seconds timeout) {
    while (auto a = control->next(timeout)) {
      if (a->value("id", 0) == id && !a->value("accepted", false)) return a;
    }
    return std::nullopt;
  }

  void start(const std::vector<AxisSpec>& axes,
             const std::string& limits = "{velocity: 200, acceleration: 4000, current: 9}") {
    // The emulated drive is hardware with its own clock: where we may, it runs above the daemon's
    // real-time priority so that a shared, single-CPU test machine does not make it late.
    std::vector<std::string> v;
    if (::geteuid() == 0) v = {"chrt", "-f", "70"};
    for (const char* a : {JOULE_VDRIVE_EXE, "--iface", "vcan0", "--encoder", "1048576"}) v.push_back(a);
    for (const auto& a : vdrive_extra) v.push_back(a);
    for (const auto& a : axes) {
      if (drives_from_config) break;
      v.push_back("--node");
      v.push_back(std::to_string(a.node));
    }
    vdrive = std::make_unique<Subprocess>(v);
    std::this_thread::sleep_for(300ms);
    start_jouled(config_text(dir, axes, limits, sync, sync_period_ms));
  }
  // jouled with this configuration, its drives already there: READY, and a control client.
  void start_jouled(const std::string& yaml) {
    std::ofstream(dir + "/joule.yaml") << yaml;
    notify = std::make_unique<NotifySocket>(dir + "/notify");
    ::setenv("NOTIFY_SOCKET", (dir + "/notify").c_str(), 1);
    ::setenv("WATCHDOG_USEC", "1000000", 1);
    // jouled's log goes to a file: a pipe nobody reads would fill and block the daemon's logging.
    daemon = std::make_unique<Subprocess>(std::vector<std::string>{
        "sh", "-c", std::string("exec ") + JOULED_EXE + " --config " + dir + "/joule.yaml 2>" + dir + "/jouled.log"});
    ::unsetenv("NOTIFY_SOCKET");
    ::unsetenv("WATCHDOG_USEC");
    ASSERT_TRUE(notify->until("READY=1", 20s)) << "jouled did not become ready:\n" << output();
    control = std::make_unique<Control>(dir + "/jouled.sock");
    ASSERT_TRUE(control->connected());
  }
  std::string output() {
    std::ifstream in(dir + "/jouled.log");
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  double true_energy(unsigned node, unsigned sub) {
    const Json a =
        control->call({{"cmd", "sdo-read"}, {"node", node}, {"index", "0x2000"}, {"sub", sub}, {"type", "f64"}});
    EXPECT_TRUE(a.value("ok", false)) << a.dump();
    return std::stod(a.value("value", "nan"));
  }
  double true_copper(unsigned node) { return true_energy(node, 1); }
  // Issue 16's robot on vcan: a base on vcan0 (left: node 2, csp; right: node 3, csv) and an arm
  // on vcan1 (shoulder: node 2, csp), each bus's drives a joule-vdrive of their own, one jouled
  // with `source` as both buses' SYNC (bus.sync).
  void start_two_buses(const std::string& source) {
    std::vector<std::string> chrt;
    if (::geteuid() == 0) chrt = {"chrt", "-f", "70"};
    auto drives = [&](const char* iface, std::vector<const char*> nodes) {
      std::vector<std::string> v = chrt;
      for (const char* a : {JOULE_VDRIVE_EXE, "--iface", iface, "--encoder", "1048576", "--sync-stepped"})
        v.push_back(a);
      for (const char* n : nodes) {
        v.push_back("--node");
        v.push_back(n);
      }
      return std::make_unique<Subprocess>(v);
    };
    vdrive = drives("vcan0", {"2", "3"});
    vdrive1 = drives("vcan1", {"2"});
    std::this_thread::sleep_for(300ms);
    const std::string axis_tail =
        "    encoder_increments: 1048576\n"
        "    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0}\n"
        // Three emulated drives in two processes share user-mode-linux's one slow CPU with jouled
        // (hence SYNC every 5 ms, as the example robot has): their feedback lags at times. Tracking
        // is not what this test is about (the cycle's unit tests check it SYNC by SYNC).
        "    limits: {velocity: 200, acceleration: 4000, current: 9, following_error: 20}\n"
        // (and a loaded host has starved both emulators for more than two seconds at once: what
        // these tests fault on is a bus going down, never a lost heartbeat or lost feedback).
        "    heartbeat_timeout_ms: 5000\n"
        "    feedback_timeout_ms: 5000\n"
        "    feedback: {current_mean: \"0x2010:00\", current_delay_us: 31.25}\n";
    std::ostringstream y;
    y << "buses:\n"
      << "  - {name: base, interface: vcan0, bitrate: 1000000, sync_period_ms: 5, boot_timeout_ms: 3000, "
         "master_heartbeat_ms: 500, sync: "
      << source << "}\n"
      << "  - {name: arm, interface: vcan1, bitrate: 1000000, sync_period_ms: 5, boot_timeout_ms: 3000, "
         "master_heartbeat_ms: 500, sync: "
      << source << "}\n"
      << "axes:\n";
    for (const char* axis : {"left, bus: base, node: 2, mode: csp", "right, bus: base, node: 3, mode: csv",
                             "shoulder, bus: arm, node: 2, mode: csp"}) {
      std::string keys = axis;
      for (std::size_t at; (at = keys.find(", ")) != std::string::npos;) keys.replace(at, 2, "\n    ");
      y << "  - name: " << keys << "\n" << axis_tail;
    }
    y << "control: {socket: " << dir << "/jouled.sock, mode: \"0660\", group: root}\n"
      << "log: {directory: " << dir << "/log, trace_candump: true}\n"
      << "realtime: {priority: 50}\n";
    const std::string yaml = y.str();
    ASSERT_NO_FATAL_FAILURE(start_jouled(yaml));
  }
  // After `iface` was down: jouled logs it up again, and the axis, whose drive may have lost jouled's
  // heartbeat meanwhile and quick-stopped, moves again after a fault reset.
  bool moves_again_once_up(const std::string& iface, const std::string& axis) {
    for (int i = 0; i < 40 && output().find(iface + " is up again") == std::string::npos; ++i)
      std::this_thread::sleep_for(100ms);
    EXPECT_THAT(output(), HasSubstr(iface + " is up again"));
    for (int i = 0; i < 20; ++i) {
      control->call({{"cmd", "fault-reset"}, {"axes", {axis}}});
      std::this_thread::sleep_for(300ms);
      if (move({{axis, 0.0}}, {{"duration", 1.0}}).value("ok", false)) return true;
    }
    return false;
  }
  Json move(Json targets, Json extra = Json::object()) {
    Json r = {{"cmd", "move"}, {"targets", targets}, {"wait", true}};
    for (auto& [k, v] : extra.items()) r[k] = v;
    return control->call(r, 20s);
  }
  // The emulator's positions (rad, motor side) by node, from its energy file (--energy-file).
  std::map<unsigned, double> truth_positions(std::size_t drives = 3) {
    std::filesystem::remove(dir + "/truth.jsonl");
    vdrive->signal(SIGUSR1);
    std::map<unsigned, double> p;
    for (int i = 0; i < 100 && p.size() < drives; ++i) {
      std::this_thread::sleep_for(20ms);
      std::ifstream in(dir + "/truth.jsonl");
      std::string line;
      p.clear();
      while (std::getline(in, line)) {
        const Json j = Json::parse(line, nullptr, false);
        if (j.is_object()) p[j.value("node", 0U)] = j.value("position_rad", 0.0);
      }
    }
    EXPECT_EQ(p.size(), drives);
    return p;
  }
  std::size_t logged_moves() {
    std::ifstream in(dir + "/log/moves.jsonl");
    std::size_t n = 0;
    std::string line;
    while (std::getline(in, line)) n += !line.empty();
    return n;
  }
};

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
    const Json a = move({{"a", target}}, {{"duration", 0.3}, {"profile", kind}});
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
  ASSERT_NO_FATAL_FAILURE(into_the_move("a", 1500ms));  // 2.4 rad into it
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
  ASSERT_NO_FATAL_FAILURE(start({{"a", 2, "csv"}}));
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

// The issue's identification check on vcan, through jouled: joule-vdrive's motor (seeded random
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
  for (const Json& r : (*end)["records"]) by_axis[r.value("axis", "")] = r;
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
  ASSERT_TRUE(both.value("ok", false)) << both.dump() << output();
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
}  // namespace joule
