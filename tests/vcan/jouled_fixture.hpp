// SPDX-License-Identifier: Apache-2.0
#pragma once
// The fixture of jouled's tests on real SocketCAN: joule-vdrive drives, the daemon with a YAML
// config, its control socket (as joulectl speaks it) and a real systemd notify socket.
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
#include <functional>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "control_client.hpp"
#include "read_file.hpp"
#include "seed.hpp"
#include "subprocess.hpp"

namespace joule::vcan {

// For the fixture and the test files that include it.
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
inline std::string direct_sdo(const std::string& iface, unsigned node, const std::string& index, const char* type,
                              const char* sub = "0") {
  std::string out;
  // Where we may, above jouled's real-time priority (50) and below the emulator's (70): with a
  // kernel SYNC both run every period, and a loaded user-mode-linux left a plain process no time.
  std::vector<std::string> argv;
  if (::geteuid() == 0) argv = {"chrt", "-f", "60"};
  for (const std::string& a :
       {std::string(JOULECTL_EXE), std::string("--iface"), iface, std::string("--timeout"), std::string("2000"),
        std::string("sdo"), std::string("read"), std::to_string(node), index, std::string(sub), std::string(type)})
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
inline void expect_no_sync_reaches(const std::vector<std::pair<std::string, unsigned>>& drives) {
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
inline std::string config_text(const std::string& dir, const std::vector<AxisSpec>& axes, const std::string& limits,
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
  bool drives_from_config = false;                // joule-vdrive's drives come from a --config file in vdrive_extra
  std::function<void(std::string&)> edit_config;  // changes to jouled's YAML before it starts
  std::string sync = "user";                      // bus.sync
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
  // Until the axis's reported position has gone past `rad` (by the daemon's own feedback, not the
  // clock: a loaded user-mode-linux runs the SYNC-stepped bus slower than the wall clock).
  void into_the_move_past(const std::string& axis, double rad) {
    Control poll(dir + "/jouled.sock");
    const auto until = std::chrono::steady_clock::now() + 30s;
    for (double at = 0.0; at < rad; std::this_thread::sleep_for(10ms)) {
      const Json st = poll.call({{"cmd", "status"}});
      for (const Json& a : st.value("axes", Json::array())) {
        if (a.value("axis", "") == axis && a["position_rad"].is_number()) at = a["position_rad"].get<double>();
      }
      ASSERT_LT(std::chrono::steady_clock::now(), until)
          << "axis " << axis << " never passed " << rad << " rad: " << output();
    }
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
    std::string yaml = config_text(dir, axes, limits, sync, sync_period_ms);
    if (edit_config) edit_config(yaml);
    start_jouled(yaml);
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
  std::string output() { return testing::read_file(dir + "/jouled.log"); }
  // The emulator's truth, read over SDO. An instrument read, so one that timed out (a starved
  // user-mode-linux answers late), or whose late answer the server then took for a command it
  // does not know (0x05040001), is read again, twice at most; any other failure counts.
  double true_energy(unsigned node, unsigned sub, const char* index = "0x2000") {
    Json a;
    for (int attempt = 0; attempt < 3; ++attempt) {
      a = control->call({{"cmd", "sdo-read"}, {"node", node}, {"index", index}, {"sub", sub}, {"type", "f64"}});
      const std::string abort = a.value("abort_code", "");
      if (a.value("ok", false) || (abort != "0x05040000" && abort != "0x05040001")) break;
    }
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

}  // namespace joule::vcan
