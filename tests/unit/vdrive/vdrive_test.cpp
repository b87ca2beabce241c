// SPDX-License-Identifier: Apache-2.0
// joule-vdrive's drive on a loopback bus: its EDS, SDO aborts of its dictionary, fault
// injection and the following-error fault with its EMCY, deterministic SYNC by SYNC.
#include "joule/vdrive/virtual_drive.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/eds.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/drives/setup.hpp"
#include "joule/profiles/plan.hpp"
#include "joule/vdrive/config.hpp"

namespace joule::vdrive {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;

TEST(Vdrive, the_shipped_eds_is_the_dictionarys_and_the_reader_accepts_it) {
  canopen::LoopbackNetwork net;
  auto bus = net.connect();
  VirtualDrive drive(*bus, VirtualDriveConfig{});
  std::ostringstream generated;
  canopen::slave::write_eds(generated, drive.dictionary(), "joule-vdrive", "joule");
  std::ifstream shipped(JOULE_SOURCE_DIR "/drives/joule-vdrive.eds");
  std::stringstream file;
  file << shipped.rdbuf();
  EXPECT_EQ(file.str(), generated.str()) << "regenerate: build/vdrive/joule-vdrive --write-eds drives/joule-vdrive.eds";
  const canopen::Eds eds = canopen::Eds::load(JOULE_SOURCE_DIR "/drives/joule-vdrive.eds");
  EXPECT_EQ(eds.device_info("ProductName"), "joule-vdrive");
  EXPECT_EQ(canopen::evaluate_eds_value(eds.find(0x1000, 0)->default_value, 2), 0x00020192);
  drives::DriveSetupConfig c;
  EXPECT_THAT(canopen::check_mapping(eds, drives::cycle_rpdo(c).mapping, canopen::PdoDirection::kReceive),
              ::testing::IsEmpty());
  EXPECT_THAT(canopen::check_mapping(eds, drives::cycle_tpdo(c, drives::CurrentFeedback::kCurrent).mapping,
                                     canopen::PdoDirection::kTransmit),
              ::testing::IsEmpty());
  EXPECT_EQ(eds.find(0x6041, 0)->access, canopen::Access::kReadOnly);
  EXPECT_TRUE(eds.find(0x607A, 0)->pdo_mappable);
  // CiA 402 lets a master switch modes by PDO: 0x6060 maps into an RPDO (python-canopen does).
  EXPECT_TRUE(eds.find(0x6060, 0)->pdo_mappable);
  canopen::PdoMapping m = canopen::PdoMapping::of({{0x6040, 0, 16}, {0x6060, 0, 8}});
  EXPECT_THAT(canopen::check_mapping(eds, m, canopen::PdoDirection::kReceive), ::testing::IsEmpty());
  // The period-mean current streams beside the velocity in TPDO 2.
  c.current_mean_index = kCurrentMeanObject;
  EXPECT_THAT(canopen::check_mapping(eds, drives::cycle_velocity_tpdo(c).mapping, canopen::PdoDirection::kTransmit),
              ::testing::IsEmpty());
}

// --heartbeat-ms is the drive's power-on 0x1017, as a real drive's stored value: a reset node
// (a test that boots it again because candump bound late) brings it back, not the standard's 0.
TEST(Vdrive, its_power_on_heartbeat_time_comes_back_after_a_reset_node) {
  canopen::LoopbackNetwork net;
  auto bus = net.connect();
  VirtualDriveConfig config;
  config.heartbeat_ms = 50;
  VirtualDrive drive(*bus, config);
  const std::chrono::steady_clock::time_point t{};
  drive.boot(t);
  EXPECT_EQ(drive.dictionary().get_int(canopen::od::kProducerHeartbeatTime, 0), 50);
  drive.dictionary().set_int(canopen::od::kProducerHeartbeatTime, 0, 1000);
  drive.on_frame(canopen::nmt_frame(canopen::NmtCommand::kResetNode, config.node), t);
  drive.poll(t + 10ms);
  EXPECT_EQ(drive.dictionary().get_int(canopen::od::kProducerHeartbeatTime, 0), 50);
}

// A drive and a master on a loopback bus: frames in, the drive's answers out.
class VdriveUnit : public ::testing::Test {
 protected:
  explicit VdriveUnit(const VirtualDriveConfig& config = {}) : drive(*drive_bus, config) {}
  canopen::LoopbackNetwork net;
  std::unique_ptr<canopen::LoopbackBus> drive_bus = net.connect("drive");
  std::unique_ptr<canopen::LoopbackBus> master = net.connect("master");
  VirtualDrive drive;
  VirtualDrive::TimePoint t{};

  std::vector<std::string> exchange(const std::vector<std::string>& frames) {
    for (const auto& f : frames) drive.on_frame(canopen::parse_frame(f), t);
    drive.poll(t);
    std::vector<std::string> out;
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (master->receive(r, ec)) out.push_back(canopen::format_frame(r.frame));
    return out;
  }
};

VirtualDriveConfig offering_less() {
  VirtualDriveConfig config;
  config.hidden_objects = {0x6075};
  config.statusword_after_controlword = true;
  return config;
}
class VdriveLess : public VdriveUnit {
 protected:
  VdriveLess() : VdriveUnit(offering_less()) {}
};

// A drive that offers less (hidden objects, a statusword of 0 until the first controlword): the
// hidden object aborts as absent, the statusword shows its state once a controlword came, and a
// reset node boots it up again with the object still absent.
TEST_F(VdriveLess, hidden_objects_abort_and_the_statusword_waits_for_a_controlword) {
  drive.boot(t);
  EXPECT_EQ(exchange({}), (std::vector<std::string>{"702#00"}));
  EXPECT_EQ(exchange({"602#4075600000000000"}), (std::vector<std::string>{"582#8075600000000206"}));
  EXPECT_EQ(exchange({"602#4041600000000000"}), (std::vector<std::string>{"582#4B41600000000000"}));
  EXPECT_EQ(exchange({"602#2B40600000000000"}), (std::vector<std::string>{"582#6040600000000000"}));
  EXPECT_EQ(exchange({"602#4041600000000000"})[0].substr(0, 14), "582#4B41600040");  // Switch On Disabled
  EXPECT_EQ(exchange({"000#8102"}), (std::vector<std::string>{"702#00"}));           // reset node
  EXPECT_EQ(exchange({"602#4075600000000000"}), (std::vector<std::string>{"582#8075600000000206"}));
}

TEST_F(VdriveUnit, answers_the_standard_sdo_requests_and_aborts) {
  drive.boot(t);
  EXPECT_EQ(exchange({}), (std::vector<std::string>{"702#00"}));
  EXPECT_EQ(exchange({"602#4000100000000000"}), (std::vector<std::string>{"582#4300100092010200"}));
  EXPECT_EQ(exchange({"602#4000300000000000"}), (std::vector<std::string>{"582#8000300000000206"}));  // no object
  EXPECT_EQ(exchange({"602#4018100900000000"}), (std::vector<std::string>{"582#8018100911000906"}));  // no sub-index
  EXPECT_EQ(exchange({"602#2300100001000000"}), (std::vector<std::string>{"582#8000100002000106"}));  // read-only
  EXPECT_EQ(exchange({"602#4001200000000000"}), (std::vector<std::string>{"582#8001200001000106"}));  // write-only
  EXPECT_EQ(exchange({"602#2F60600005000000"}), (std::vector<std::string>{"582#8060600030000906"}));  // mode 5
  EXPECT_EQ(exchange({"602#2B60600008000000"}),
            (std::vector<std::string>{"582#8060600012000706"}));  // 2 bytes to an i8
}

TEST_F(VdriveUnit, is_enabled_by_hand_faults_on_request_with_its_emcy_and_resets) {
  drive.boot(t);
  exchange({"000#0102"});  // operational
  // Shutdown, switch on, enable operation, each taking effect at a SYNC.
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"}) {
    exchange({cw, "080#"});
  }
  EXPECT_EQ(drive.state(), drives::State::kOperationEnabled);
  EXPECT_EQ(exchange({"602#4041600000000000"}), (std::vector<std::string>{"582#4B41600037060000"}));
  const auto out = exchange({"602#2B00210311860000"});  // 0x2100:3 = 0x8611: a following error
  ASSERT_EQ(out.size(), 2U);
  EXPECT_EQ(out[0], "082#1186210000000000");  // EMCY, error register: generic + device profile
  exchange({"080#", "080#"});                 // fault reaction, then Fault
  EXPECT_EQ(drive.state(), drives::State::kFault);
  EXPECT_EQ(exchange({"602#403F600000000000"}), (std::vector<std::string>{"582#4B3F600011860000"}));  // 0x603F
  exchange({"602#2B40600000000000", "080#"});
  const auto reset = exchange({"602#2B40600080000000", "080#"});  // fault reset, rising edge
  EXPECT_EQ(drive.state(), drives::State::kSwitchOnDisabled);
  EXPECT_EQ(reset.back(), "082#0000000000000000");  // error reset EMCY
}

// A real-time drive (its own clock) on a loopback bus, with the master's side of it.
class VdriveSupervision : public ::testing::Test {
 protected:
  static VirtualDriveConfig on_its_own_clock() {
    VirtualDriveConfig config;
    config.real_time = true;
    return config;
  }
  void send(const char* f) { drive.on_frame(canopen::parse_frame(f), t); }
  std::vector<std::string> drain() {
    std::vector<std::string> out;
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (master->receive(r, ec)) out.push_back(canopen::format_frame(r.frame));
    return out;
  }
  canopen::LoopbackNetwork net;
  std::unique_ptr<canopen::LoopbackBus> drive_bus = net.connect("drive");
  std::unique_ptr<canopen::LoopbackBus> master = net.connect("master");
  VirtualDrive drive{*drive_bus, on_its_own_clock()};
  VirtualDrive::TimePoint t{};
};

// The master's heartbeat consumed (0x1016): when it stops, EMCY 0x8130 and the reaction of
// 0x6007, here quick stop, on the drive's own clock: a CSV axis told to run at 2 turns/s, whose
// master then died, ramps to rest by itself.
TEST_F(VdriveSupervision, a_lost_master_heartbeat_quick_stops_the_drive_on_its_own_clock) {
  using namespace std::chrono_literals;
  drive.boot(t);
  send("000#0102");
  send("602#2B07600003000000");  // 0x6007 = 3: quick stop
  send("602#2316100164007F00");  // 0x1016:1 = 0x007F0064: node 127's heartbeat within 100 ms
  send("602#2F60600009000000");  // CSV
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"}) {
    send(cw);
    send("080#");
  }
  ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  send("602#23FF600000200000");  // 8192 inc/s: two turns a second
  // 0.5 s of SYNC and master heartbeat at 2 ms.
  for (int k = 0; k < 250; ++k) {
    t += 2ms;
    send("080#");
    if (k % 50 == 49) send("77F#05");  // every 100 ms, the last one now
    drive.poll(t);
  }
  EXPECT_NEAR(drive.motor().velocity_rad_s(), 4 * 3.141592653589793, 0.2);
  drain();
  // The master dies: no SYNC, no heartbeat. The drive keeps running on its own clock until the
  // consumer time passes, then quick-stops with 0x6085 and reports it.
  std::vector<std::string> frames;
  double v_at_timeout = -1;
  for (int k = 0; k < 1000; ++k) {
    t += 1ms;
    drive.poll(t);
    for (auto& f : drain()) frames.push_back(f);
    if (k == 90) v_at_timeout = drive.motor().velocity_rad_s();
  }
  EXPECT_NEAR(v_at_timeout, 4 * 3.141592653589793, 0.2);  // still running before the timeout
  // 0x605A = 2, its default: once stopped, Switch On Disabled (as a real drive, without SYNC).
  EXPECT_EQ(drive.state(), drives::State::kSwitchOnDisabled);
  EXPECT_NEAR(drive.motor().velocity_rad_s(), 0.0, 0.05);  // 0x6085 = 800 000 inc/s²: stopped in ~70 ms
  ASSERT_FALSE(frames.empty());
  EXPECT_EQ(frames.front().substr(0, 10), "082#308111");  // EMCY 0x8130, error register communication
}

// Issue 28: a master that leaves 0x60C2 at its default (1 ms) and sends SYNC every 20 ms. The
// drive measures the SYNC interval and follows each target over it, as drives that synchronise
// to the SYNC do: mid-ramp it moves at the targets' own speed (50 increments per 20 ms, 2500
// inc/s), rather than reaching each target within 1 ms and waiting there, and it ends on the last.
TEST_F(VdriveSupervision, with_0x60c2_at_its_default_the_drive_follows_at_the_measured_sync_interval) {
  using namespace std::chrono_literals;
  drive.boot(t);
  send("000#0102");
  send("602#2F60600008000000");  // CSP; 0x60C2 left alone
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"}) {
    send(cw);
    t += 20ms;
    drive.poll(t);
    send("080#");
  }
  ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  const double inc_per_rad = 4096.0 / (2.0 * 3.141592653589793);
  const double start = drive.motor().position_rad() * inc_per_rad;
  double slowest = 1e9, fastest = 0.0;
  for (int k = 1; k <= 40 + 25; ++k) {
    const auto target = static_cast<std::int32_t>(std::lround(start + 50.0 * std::min(k, 40)));
    char f[40];
    std::snprintf(f, sizeof f, "602#237A6000%02X%02X%02X%02X", target & 0xFF, (target >> 8) & 0xFF,
                  (target >> 16) & 0xFF, (static_cast<std::uint32_t>(target) >> 24) & 0xFF);
    send(f);
    for (int ms = 0; ms < 20; ++ms) {  // the drive's own clock, a millisecond at a time
      t += 1ms;
      drive.poll(t);
      if (k >= 10 && k <= 30) {
        const double v = drive.motor().velocity_rad_s() * inc_per_rad;
        slowest = std::min(slowest, v);
        fastest = std::max(fastest, v);
      }
    }
    send("080#");
  }
  std::printf("mid-ramp speed %.0f to %.0f inc/s (the targets' 2500)\n", slowest, fastest);
  // (Following 0x60C2's 1 ms instead, through its feed-forward filter: 2035 to 2779 inc/s.)
  EXPECT_GT(slowest, 0.95 * 2500.0);
  EXPECT_LT(fastest, 1.05 * 2500.0);
  EXPECT_NEAR(drive.motor().position_rad() * inc_per_rad - start, 2000.0, 1.0);
  EXPECT_EQ(drive.state(), drives::State::kOperationEnabled);
}

// Issue 28: 0x2003 latches the truth of a move alone. A CSP axis under a constant load holds
// current at rest before and after the move; the move's window runs from the SYNC whose target
// changed to the first of three at which it rests, and its copper is the motor's over exactly
// that window, which the test takes from the motor SYNC by SYNC.
TEST(VdriveMoveTruth, latches_the_moves_own_window_without_the_holding_current_around_it) {
  VirtualDriveConfig config;  // SYNC-stepped
  config.motor.load_nm = 0.05;
  canopen::LoopbackNetwork net;
  auto drive_bus = net.connect("drive");
  VirtualDrive drive{*drive_bus, config};
  VirtualDrive::TimePoint t{};
  auto send = [&](const std::string& f) { drive.on_frame(canopen::parse_frame(f), t); };
  drive.boot(t);
  send("000#0102");
  send("602#2F60600008000000");  // CSP
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"}) {
    send(cw);
    send("080#");
  }
  ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  for (int k = 0; k < 100; ++k) send("080#");  // holding against the load
  const double inc_per_rad = 4096.0 / (2.0 * 3.141592653589793);
  const double start = std::round(drive.motor().position_rad() * inc_per_rad);
  const auto plan = profiles::plan_move(profiles::Kind::kSCurve, 3.0, 0.5, profiles::Limits{});
  double copper_at_start = -1.0, copper_at_rest = -1.0, candidate = 0.0, peak = 0.0;
  int rest = 0;
  std::int32_t last = static_cast<std::int32_t>(start);
  for (int k = 1; k <= 900; ++k) {  // the move, then 0.4 s holding
    const auto target = static_cast<std::int32_t>(
        std::lround(start + plan.profile.at(std::min(k * 1e-3, plan.profile.duration())).position * inc_per_rad));
    char f[40];
    std::snprintf(f, sizeof f, "602#237A6000%02X%02X%02X%02X", target & 0xFF, (target >> 8) & 0xFF,
                  (target >> 16) & 0xFF, (static_cast<std::uint32_t>(target) >> 24) & 0xFF);
    send(f);
    // What the window should be, from the motor before this SYNC's period.
    const double copper = drive.motor().energy().copper_j;
    if (copper_at_start < 0.0 && target != last) copper_at_start = copper;
    const double speed = std::abs(drive.motor().velocity_rad_s());
    if (copper_at_start >= 0.0) peak = std::max(peak, speed);
    const bool at_rest = target == last && speed <= 0.01 * peak + 1e-9;
    rest = copper_at_start >= 0.0 && copper_at_rest < 0.0 && at_rest ? rest + 1 : 0;
    if (rest == 1) candidate = copper;
    if (rest == 50) copper_at_rest = candidate;  // 50 ms at rest: the window closed at its first SYNC
    last = target;
    send("080#");
  }
  const VirtualDrive::MoveTruth truth = drive.move_truth();
  EXPECT_EQ(truth.moves, 1U);
  EXPECT_FALSE(truth.running);
  ASSERT_GT(copper_at_start, 0.0);  // the load's holding current before the move
  ASSERT_GT(copper_at_rest, copper_at_start);
  EXPECT_NEAR(truth.energy.copper_j, copper_at_rest - copper_at_start, 1e-12);
  EXPECT_GT(truth.duration_s, 0.5);
  EXPECT_LT(truth.duration_s, 0.6);  // the move and the servo's settling, not the rest after it
  // Holding 0.05 N·m at 0.1 N·m/A and 1 ohm is 0.25 W: 0.1 s before and 0.35 s after the window.
  EXPECT_NEAR(drive.motor().energy().copper_j - truth.energy.copper_j, 0.25 * 0.45, 0.25 * 0.1);
  EXPECT_NEAR(truth.energy.load_j, config.motor.load_nm * 3.0, 0.05 * config.motor.load_nm * 3.0);
}

// The emulator's process not scheduled for a while (a loaded host) is not the master going
// silent: it could hear nothing meanwhile, and its consumer counts from when it runs again. A
// master that stays silent after that is still lost, one consumer time later.
TEST_F(VdriveSupervision, a_stall_of_the_emulator_itself_does_not_lose_the_master) {
  using namespace std::chrono_literals;
  auto emcys = [&] {
    std::size_t n = 0;
    for (const std::string& f : drain()) n += f.rfind("082#3081", 0) == 0 ? 1U : 0U;
    return n;
  };
  drive.boot(t);
  send("000#0102");
  send("602#2316100164007F00");  // node 127's heartbeat within 100 ms
  send("77F#05");
  drive.poll(t);
  emcys();
  const auto since = t;
  t += 500ms;  // not scheduled for half a second
  drive.resumed_after_stall(since, t);
  drive.poll(t);
  t += 50ms;
  drive.poll(t);
  EXPECT_EQ(emcys(), 0U) << "the stall is not the master's";
  t += 100ms;
  drive.poll(t);
  EXPECT_EQ(emcys(), 1U) << "silent a consumer time after the stall: lost";
}

TEST_F(VdriveUnit, profile_position_runs_the_new_setpoint_handshake_to_the_target) {
  drive.boot(t);
  exchange({"000#0102", "602#2F60600001000000"});  // pp
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"})
    exchange({cw, "080#"});
  ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  exchange({"602#237A600000200000"});          // target 8192 increments: two turns
  exchange({"602#2B4060001F000000", "080#"});  // new setpoint (bit 4)
  EXPECT_EQ(exchange({"602#4041600000000000"})[0].substr(0, 16), "582#4B4160003712");  // bit 12: acknowledged, moving
  exchange({"602#2B4060000F000000", "080#"});
  for (int k = 0; k < 3000; ++k) drive.on_frame(canopen::parse_frame("080#"), t);
  EXPECT_NEAR(drive.motor().position_rad(), 4 * 3.141592653589793, 2e-3);
  EXPECT_EQ(exchange({"602#4041600000000000"})[0].substr(0, 16), "582#4B4160003706");  // bit 10: target reached
}

TEST_F(VdriveUnit, profile_velocity_ramps_to_the_target) {
  drive.boot(t);
  exchange({"000#0102", "602#2F60600003000000"});  // pv
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"})
    exchange({cw, "080#"});
  exchange({"602#23FF600000100000"});  // 4096 inc/s
  drive.on_frame(canopen::parse_frame("080#"), t);
  EXPECT_LT(drive.motor().velocity_rad_s(), 1.0);  // the ramp has only begun
  for (int k = 0; k < 500; ++k) drive.on_frame(canopen::parse_frame("080#"), t);
  EXPECT_NEAR(drive.motor().velocity_rad_s(), 2 * 3.141592653589793, 0.01);
}

TEST_F(VdriveUnit, a_following_error_outside_the_window_trips_fault_8611_with_its_emcy) {
  drive.boot(t);
  exchange({"000#0102", "602#2F60600008000000", "602#2365600001000000"});  // csp, window 1 increment
  for (const char* cw : {"602#2B40600006000000", "602#2B40600007000000", "602#2B4060000F000000"})
    exchange({cw, "080#"});
  ASSERT_EQ(drive.state(), drives::State::kOperationEnabled);
  exchange({"602#237A600010270000"});  // 10000 increments away in one SYNC
  std::vector<std::string> out;
  for (int k = 0; k < 20; ++k) {
    const auto f = exchange({"080#"});
    out.insert(out.end(), f.begin(), f.end());
  }
  EXPECT_NE(std::find(out.begin(), out.end(), "082#1186210000000000"), out.end());
  EXPECT_EQ(drive.state(), drives::State::kFault);
}

TEST_F(VdriveUnit, injected_sdo_delay_and_heartbeat_loss) {
  drive.boot(t);
  exchange({"602#2B00210532000000"});  // 0x2100:5 = 50 ms (its own answer is the first to wait)
  t += 50ms;
  exchange({});
  EXPECT_TRUE(exchange({"602#4000100000000000"}).empty());
  t += 49ms;
  EXPECT_TRUE(exchange({}).empty());
  t += 1ms;
  EXPECT_EQ(exchange({}), (std::vector<std::string>{"582#4300100092010200"}));
  exchange({"602#2B00210500000000"});  // no delay
  t += 50ms;
  exchange({"602#2B17100064000000"});  // heartbeat every 100 ms
  t += 100ms;
  EXPECT_EQ(exchange({}), (std::vector<std::string>{"702#7F"}));
  exchange({"602#2F00210100000000"});  // 0x2100:1 = 0: the heartbeat stops
  for (int i = 0; i < 5; ++i) {
    t += 100ms;
    EXPECT_TRUE(exchange({}).empty());
  }
}

TEST(VdriveConfig, a_yaml_file_gives_each_drive_its_motor) {
  const auto drives = parse_config(R"(drives:
  - node: 2
    name: lift
    motor: {inertia: 2.0e-4, resistance: 0.9, torque_constant: 0.11, coulomb: 0.005, load: 0.02}
    encoder: 10000
    heartbeat_ms: 100
  - node: 3
)");
  ASSERT_EQ(drives.size(), 2U);
  EXPECT_EQ(drives[0].config.node, 2);
  EXPECT_EQ(drives[0].config.name, "lift");
  EXPECT_DOUBLE_EQ(drives[0].config.motor.inertia_kg_m2, 2e-4);
  EXPECT_DOUBLE_EQ(drives[0].config.motor.load_nm, 0.02);
  EXPECT_DOUBLE_EQ(drives[0].config.increments_per_revolution, 10000);
  EXPECT_EQ(drives[0].heartbeat_ms, 100U);
  EXPECT_EQ(drives[1].config.node, 3);
}

TEST(VdriveConfig, mistakes_are_refused_with_file_line_column_and_key) {
  auto message = [](const std::string& text) {
    try {
      parse_config(text, "vdrive.yaml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_THAT(message("drives:\n  - node: 2\n    motor: {inertai: 1e-4}\n"),
              HasSubstr("vdrive.yaml:3:13: unknown key 'inertai' in motor"));
  EXPECT_THAT(message("drives:\n  - node: 2\n  - node: 2\n"), HasSubstr("vdrive.yaml:3:11: node 2 is defined twice"));
  EXPECT_THAT(message("drives:\n  - node: 200\n"), HasSubstr("node must be an integer 1..127"));
  EXPECT_THAT(message("drives:\n  - node: 2\n    motor: {resistance: -1}\n"),
              HasSubstr("resistance = -1 Ω must be >= 0 Ω"));
  EXPECT_THAT(message("drivers: []\n"), HasSubstr("unknown key 'drivers'"));
  EXPECT_THAT(message("drives: [\n"), HasSubstr("vdrive.yaml:"));
}

// joule-vdrive as the drive an EDS describes (issue 30's actuator): the objects it lacks are gone,
// its modes and identity are the EDS's, a const mapping cannot be written (fixed PDOs), the
// homing methods only the EDS has are readable; the truth objects stay for the tests.
TEST(Vdrive, takes_its_objects_modes_and_fixed_mappings_from_an_eds) {
  canopen::LoopbackNetwork net;
  auto bus = net.connect();
  VirtualDriveConfig c;
  c.node = 2;
  c.eds = JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds";
  VirtualDrive drive(*bus, c);
  auto& od = drive.dictionary();
  for (const std::uint16_t lacks :
       std::initializer_list<std::uint16_t>{0x60C2, 0x60FF, 0x606C, 0x6077, 0x6078, 0x6075, 0x2010, 0x1601, 0x1A01})
    EXPECT_FALSE(od.has_index(lacks)) << std::hex << lacks;
  EXPECT_TRUE(od.has_index(0x2000));  // the truth stays
  EXPECT_EQ(od.get_int(0x1000, 0), 0x00420192);
  EXPECT_EQ(od.get_int(0x1018, 1), 0x4D2);
  EXPECT_EQ(od.get_int(0x6502, 0), 0x21);
  EXPECT_EQ(od.get_int(0x1602, 0), 2);
  EXPECT_EQ(od.get_int(0x1602, 2), 0x607A0020);
  EXPECT_EQ(od.get_int(0x1A02, 2), 0x60640020);
  EXPECT_EQ(od.get_int(0x1402, 1), 0x402);
  const std::array<std::uint8_t, 4> entry{0x20, 0x00, 0x7A, 0x60};
  EXPECT_EQ(od.write(0x1600, 1, entry), canopen::SdoAbort::kWriteOfReadOnly);  // fixed: const
  const std::array<std::uint8_t, 1> csp{8}, pp{1};
  EXPECT_EQ(od.write(0x6060, 0, csp), canopen::SdoAbort::kInvalidValue);  // not in 0x6502
  EXPECT_FALSE(od.write(0x6060, 0, pp));
  const std::array<std::uint8_t, 2> option{1, 0};
  EXPECT_EQ(od.write(0x605A, 0, option), canopen::SdoAbort::kWriteOfReadOnly);
  EXPECT_EQ(od.get_int(0x60E3, 3), 37);
  // A reset of communication restores the EDS's mappings, not the model's own.
  od.reset(0x1000, 0x1FFF);
  EXPECT_EQ(od.get_int(0x1602, 2), 0x607A0020);
}

}  // namespace
}  // namespace joule::vdrive
