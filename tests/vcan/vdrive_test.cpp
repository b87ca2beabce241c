// SPDX-License-Identifier: Apache-2.0
// joule-vdrive on real SocketCAN: seen by candump, answered to cansend, commissioned by joulectl,
// and brought to Operation Enabled in CSP and CSV by joule's own master side.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/master.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/drives/cyclic_drive.hpp"
#include "joule/drives/setup.hpp"
#include "subprocess.hpp"

namespace joule {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using testing::Subprocess;

std::string energy_path() { return ::testing::TempDir() + "vdrive_energy.jsonl"; }

// The emulated drive is hardware with its own clock: where we may, it runs at a real-time priority
// so that a loaded, single-CPU user-mode-linux does not hold it up.
Subprocess start_vdrive(const char* iface = "vcan0") {
  std::vector<std::string> v;
  if (::geteuid() == 0) v = {"chrt", "-f", "70"};
  for (const std::string& a : {std::string(JOULE_VDRIVE_EXE), std::string("--iface"), std::string(iface),
                               std::string("--node"), std::string("2"), std::string("--heartbeat-ms"),
                               std::string("50"), std::string("--energy-file"), energy_path()})
    v.push_back(a);
  return Subprocess(v);
}

// joulectl direct mode on vcan0: exit status and output.
std::pair<int, std::string> run(std::vector<std::string> args) {
  args.insert(args.begin(), {JOULECTL_EXE, "--iface", "vcan0"});
  Subprocess p(args);
  std::string out;
  while (auto line = p.read_line(20s)) out += *line + "\n";
  return {p.wait(20s), out};
}

// Reads candump lines until one contains `what`, poking the bus with `poke` after each read that
// did not find it (never before: the answer may be on its way). A reset node keeps the drive's
// --heartbeat-ms: its power-on value, as a real drive's stored 0x1017.
std::optional<std::string> candump_until(Subprocess& candump, const std::string& what,
                                         const std::vector<std::string>& poke) {
  for (int attempt = 0; attempt < 50; ++attempt) {
    // A bounded read: heartbeats keep coming while the line looked for may have been missed.
    for (int lines = 0; lines < 20; ++lines) {
      const auto line = candump.read_line(200ms);
      if (!line) break;
      if (line->find(what) != std::string::npos) return line;
    }
    if (!poke.empty()) testing::run(poke);
  }
  return std::nullopt;
}

TEST(Vdrive, boot_up_and_heartbeat_are_seen_by_candump) {
  Subprocess candump({"candump", "-L", "vcan0,702:7FF"});
  std::this_thread::sleep_for(200ms);
  Subprocess vdrive = start_vdrive();
  // If candump bound after the boot-up went out, an NMT reset node boots the drive again.
  const auto boot = candump_until(candump, "702#00", {"cansend", "vcan0", "000#8102"});
  ASSERT_TRUE(boot) << "no boot-up";
  const auto beat = candump_until(candump, "702#7F", {});
  ASSERT_TRUE(beat) << "no pre-operational heartbeat";
  EXPECT_EQ(canopen::parse_log_line(*beat).frame, canopen::parse_frame("702#7F"));
  vdrive.signal(SIGTERM);
  EXPECT_EQ(vdrive.wait(10s), 0);
}

TEST(Vdrive, an_sdo_upload_sent_with_cansend_is_answered) {
  Subprocess vdrive = start_vdrive();
  Subprocess candump({"candump", "-L", "vcan0,582:7FF"});
  const auto answer = candump_until(candump, "582#", {"cansend", "vcan0", "602#4000100000000000"});
  ASSERT_TRUE(answer);
  EXPECT_THAT(*answer, HasSubstr("582#4300100092010200"));
}

TEST(Vdrive, joulectl_commissions_it) {
  Subprocess vdrive = start_vdrive();
  std::this_thread::sleep_for(300ms);
  // The drive may still be starting on a loaded machine: scan until it answers.
  auto [status, out] = run({"scan"});
  for (int attempt = 0; attempt < 10 && status != 0; ++attempt) std::tie(status, out) = run({"scan"});
  EXPECT_EQ(status, 0) << out;
  EXPECT_THAT(out, HasSubstr("2     0x00020192   402"));
  EXPECT_THAT(out, HasSubstr("0x4A4F554C"));
  std::tie(status, out) = run({"sdo", "read", "2", "0x1008", "0", "string"});
  EXPECT_EQ(out, "joule-vdrive\n");
  std::tie(status, out) = run({"sdo", "write", "2", "0x6060", "0", "i8", "9"});
  EXPECT_EQ(status, 0) << out;
  std::tie(status, out) = run({"sdo", "read", "2", "0x6061", "0", "i8"});
  EXPECT_EQ(out, "9\n");
  std::tie(status, out) = run({"sdo", "write", "2", "0x6060", "0", "i8", "5"});
  EXPECT_EQ(status, 1);
  EXPECT_THAT(out, HasSubstr("SDO abort 0x06090030"));
  std::tie(status, out) = run({"sdo", "read", "2", "0x2000", "1", "f64"});
  EXPECT_EQ(status, 0) << out;
  std::tie(status, out) = run({"--block", "sdo", "read", "2", "0x1008", "0", "string"});
  EXPECT_EQ(out, "joule-vdrive\n");  // block upload from the drive's server
  std::tie(status, out) = run({"sdo", "read", "2", "0x1008", "0", "string", "--block"});
  EXPECT_EQ(out, "joule-vdrive\n");  // the global options are taken after the subcommand too
}

TEST(Vdrive, joulectl_writes_and_reads_back_every_type_and_a_large_domain_by_block_transfer) {
  Subprocess vdrive = start_vdrive();
  std::this_thread::sleep_for(300ms);
  const std::vector<std::tuple<const char*, const char*, const char*, const char*>> cases{
      {"1", "u8", "200", "200 (0xC8)"},
      {"2", "u16", "0xBEEF", "48879 (0xBEEF)"},
      {"3", "u32", "4000000000", "4000000000 (0xEE6B2800)"},
      {"4", "u64", "18446744073709551615", "18446744073709551615 (0xFFFFFFFFFFFFFFFF)"},
      {"5", "i8", "-128", "-128"},
      {"6", "i16", "-30000", "-30000"},
      {"7", "i32", "-2000000000", "-2000000000"},
      {"8", "i64", "-9000000000000000000", "-9000000000000000000"},
      {"9", "f32", "1.5", "1.5"},
      {"10", "f64", "-0.125", "-0.125"},
      {"11", "string", "a name longer than four bytes", "a name longer than four bytes"},
  };
  for (const auto& [sub, type, value, shown] : cases) {
    auto [w, wout] = run({"sdo", "write", "2", "0x2200", sub, type, value});
    EXPECT_EQ(w, 0) << type << ": " << wout;
    auto [r, rout] = run({"sdo", "read", "2", "0x2200", sub, type});
    EXPECT_EQ(r, 0) << type;
    EXPECT_EQ(rout, std::string(shown) + "\n") << type;
  }
  // 40 000 bytes: block download (auto, above 64 bytes), block upload (domain reads), compared.
  const std::string in = ::testing::TempDir() + "vdrive_domain.bin", out = ::testing::TempDir() + "vdrive_domain.out";
  {
    std::ofstream f(in, std::ios::binary);
    for (int i = 0; i < 40000; ++i) f.put(static_cast<char>((i * 7 + i / 256) & 0xFF));
  }
  auto [w, wout] = run({"sdo", "write", "2", "0x2200", "12", "domain", in});
  EXPECT_EQ(w, 0) << wout;
  auto [r, rout] = run({"sdo", "read", "2", "0x2200", "12", "domain", out});
  EXPECT_EQ(r, 0) << rout;
  std::ifstream a(in, std::ios::binary), b(out, std::ios::binary);
  std::stringstream sa, sb;
  sa << a.rdbuf();
  sb << b.rdbuf();
  EXPECT_EQ(sa.str().size(), 40000U);
  EXPECT_EQ(sa.str(), sb.str());
  auto [n, nout] = run({"--no-block", "sdo", "read", "2", "0x2200", "12", "domain", out});  // segmented, same bytes
  EXPECT_EQ(n, 0) << nout;
}

class VdriveMaster : public ::testing::Test {
 protected:
  // Enables node 2 in `mode` and runs `cycles` SYNC cycles of 5 ms with `setpoint` (rad, rad/s).
  drives::Feedback run(drives::StreamMode mode, double setpoint, int cycles) {
    canopen::SocketCanBus bus("vcan0");
    drives::DriveSetupConfig cfg;
    cfg.node = 2;
    cfg.mode = mode;
    cfg.sync_period = 5ms;
    cfg.heartbeat = 50ms;
    const drives::DriveInfo info = drives::setup_drive(bus, cfg);
    EXPECT_TRUE(info.has_current_actual);
    canopen::Master master(bus);
    master.add_node(2, {}, 200ms);
    EXPECT_FALSE(master.nmt().command(canopen::NmtCommand::kStart, 2));
    drives::DriveUnits units;
    units.increments_per_revolution = 4096;
    units.rated_current_a = info.rated_current_ma / 1000.0;
    drives::CyclicDrive drive(2, mode, units, info.current_feedback);
    // As jouled's vcan tests allow: a loaded user-mode-linux may hold the drive for up to 2 s (400
    // SYNCs), and its late answers are its own, not a second source.
    drive.set_feedback_timeout(400);
    auto t = std::chrono::steady_clock::now();
    drive.enable(t);
    canopen::ReceivedFrame r;
    std::error_code ec;
    bool enabled_seen = false;
    for (int k = 0; k < cycles + 400 && (!enabled_seen || cycles-- > 0); ++k) {
      canopen::Frame rpdo;
      drive.make_rpdo(setpoint, t, rpdo);
      bus.send(rpdo);
      bus.send(master.sync().next());
      drive.on_sync();  // the drive answers it with one TPDO each
      std::this_thread::sleep_for(5ms);
      t = std::chrono::steady_clock::now();
      while (bus.receive(r, ec)) drive.on_frame(r.frame, t);
      enabled_seen = enabled_seen || drive.enabler().status() == drives::EnableStatus::kEnabled;
    }
    EXPECT_TRUE(enabled_seen) << drives::describe(drive.enabler().failure(), 2000ms);
    EXPECT_EQ(drive.feedback().state, drives::State::kOperationEnabled);
    return drive.feedback();
  }
};

TEST_F(VdriveMaster, a_drive_is_brought_to_operation_enabled_in_csp_and_moves) {
  std::remove(energy_path().c_str());  // what SIGUSR1 writes must be this run's
  Subprocess vdrive = start_vdrive();
  std::this_thread::sleep_for(300ms);
  const drives::Feedback f = run(drives::StreamMode::kCsp, 1.0, 200);  // 1 rad, held for 1 s of SYNCs
  EXPECT_NEAR(f.position_rad, 1.0, 0.01);
  vdrive.signal(SIGUSR1);  // the energy file, written while running
  std::string dumped;
  for (int i = 0; i < 50 && dumped.find("copper_j") == std::string::npos; ++i) {
    std::this_thread::sleep_for(100ms);
    std::ifstream f1(energy_path());
    std::stringstream s1;
    s1 << f1.rdbuf();
    dumped = s1.str();
  }
  EXPECT_THAT(dumped, HasSubstr("\"position_rad\":"));
  vdrive.signal(SIGTERM);
  EXPECT_EQ(vdrive.wait(10s), 0);
  std::ifstream in(energy_path());
  std::stringstream s;
  s << in.rdbuf();
  EXPECT_THAT(s.str(), HasSubstr("\"node\":2"));
  EXPECT_THAT(s.str(), HasSubstr("\"copper_j\":"));
}

TEST_F(VdriveMaster, a_drive_is_brought_to_operation_enabled_in_csv_and_turns) {
  Subprocess vdrive = start_vdrive();
  std::this_thread::sleep_for(300ms);
  const drives::Feedback f = run(drives::StreamMode::kCsv, 10.0, 100);
  EXPECT_NEAR(f.velocity_rad_s, 10.0, 0.5);
}

}  // namespace
}  // namespace joule
