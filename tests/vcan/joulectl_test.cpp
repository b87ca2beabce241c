// SPDX-License-Identifier: Apache-2.0
// joulectl's direct mode on real SocketCAN against a scripted CANopen node (node 5) that answers
// expedited and segmented SDO and records NMT commands. The full drive is joule-vdrive's (issue 5).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <map>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "subprocess.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;

class ScriptedNode {
 public:
  ScriptedNode() : bus_("vcan0") {
    const std::array filters{Filter::standard(0x605), Filter::standard(0x000)};
    bus_.set_filters(filters);
    objects_[{0x1000, 0}] = {0x92, 0x01, 0x02, 0x00};
    objects_[{0x1018, 1}] = {0x78, 0x56, 0x34, 0x12};
    objects_[{0x1018, 2}] = {0x02, 0x04, 0x00, 0x00};
    objects_[{0x1018, 3}] = {0x00, 0x00, 0x01, 0x00};
    objects_[{0x1018, 4}] = {0x2A, 0x00, 0x00, 0x00};
    const std::string name = "scripted CiA 402 node";
    objects_[{0x1008, 0}] = {name.begin(), name.end()};
    objects_[{0x1017, 0}] = {0x00, 0x00};
    thread_ = std::thread([this] { run(); });
  }
  ~ScriptedNode() {
    stop_ = true;
    thread_.join();
  }
  std::vector<std::uint8_t> object(std::uint16_t i, std::uint8_t s) {
    std::lock_guard lock(mutex_);
    return objects_[{i, s}];
  }
  std::vector<std::string> nmt() {
    std::lock_guard lock(mutex_);
    return nmt_;
  }

 private:
  void reply(std::array<std::uint8_t, 8> b) { bus_.send(Frame::data(0x585, b)); }
  void run() {
    ReceivedFrame r;
    std::error_code ec;
    std::vector<std::uint8_t> upload;
    std::size_t at = 0;
    bool toggle = false;
    std::vector<std::uint8_t> download;
    std::pair<std::uint16_t, std::uint8_t> key{};
    while (!stop_) {
      if (!bus_.wait(10ms, ec) || !bus_.receive(r, ec)) continue;
      const Frame& f = r.frame;
      std::lock_guard lock(mutex_);
      if (f.id() == 0x000) {
        nmt_.push_back(format_frame(f));
        continue;
      }
      if (f.dlc() != 8) continue;
      const std::uint8_t cs = f[0] >> 5;
      if (cs == 2 || cs == 1) key = {static_cast<std::uint16_t>(f[1] | f[2] << 8), f[3]};
      const auto it = objects_.find(key);
      if ((cs == 2 || cs == 1) && it == objects_.end()) {
        reply({0x80, f[1], f[2], f[3], 0x00, 0x00, 0x02, 0x06});
      } else if (cs == 2 && it->second.size() <= 4) {
        std::array<std::uint8_t, 8> b{static_cast<std::uint8_t>(0x43 | ((4 - it->second.size()) << 2)), f[1], f[2],
                                      f[3]};
        std::copy(it->second.begin(), it->second.end(), b.begin() + 4);
        reply(b);
      } else if (cs == 2) {
        upload = it->second;
        at = 0;
        toggle = false;
        const auto n = static_cast<std::uint32_t>(upload.size());
        reply({0x41, f[1], f[2], f[3], static_cast<std::uint8_t>(n), static_cast<std::uint8_t>(n >> 8), 0, 0});
      } else if (cs == 3) {
        const std::size_t len = std::min<std::size_t>(7, upload.size() - at);
        std::array<std::uint8_t, 8> b{};
        b[0] = static_cast<std::uint8_t>((toggle ? 0x10 : 0) | ((7 - len) << 1) | (at + len == upload.size() ? 1 : 0));
        std::copy_n(upload.begin() + static_cast<std::ptrdiff_t>(at), len, b.begin() + 1);
        at += len;
        toggle = !toggle;
        reply(b);
      } else if (cs == 1 && (f[0] & 0x02) != 0) {
        const std::size_t n = 4 - ((f[0] >> 2) & 3);
        if (n != it->second.size()) {
          reply({0x80, f[1], f[2], f[3], 0x10, 0x00, 0x07, 0x06});
        } else {
          it->second.assign(f.payload().begin() + 4, f.payload().begin() + 4 + static_cast<std::ptrdiff_t>(n));
          reply({0x60, f[1], f[2], f[3]});
        }
      } else {
        reply({0x80, f[1], f[2], f[3], 0x01, 0x00, 0x04, 0x05});  // only what the script knows
      }
    }
  }

  SocketCanBus bus_;
  std::mutex mutex_;
  std::map<std::pair<std::uint16_t, std::uint8_t>, std::vector<std::uint8_t>> objects_;
  std::vector<std::string> nmt_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

struct Run {
  int status;
  std::string out;
};
Run joulectl(std::vector<std::string> args) {
  args.insert(args.begin(), {JOULECTL_EXE, "--iface", "vcan0"});
  joule::testing::Subprocess p(args);
  std::string out;
  while (auto line = p.read_line(10s)) out += *line + "\n";
  return {p.wait(10s), out};
}

TEST(JoulectlDirect, sdo_read_of_every_size_and_a_string) {
  ScriptedNode node;
  auto r = joulectl({"sdo", "read", "5", "0x1000", "0", "u32"});
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(r.out, "131474 (0x00020192)\n");
  r = joulectl({"sdo", "read", "5", "0x1008", "0", "string"});  // segmented
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(r.out, "scripted CiA 402 node\n");
  r = joulectl({"sdo", "read", "5", "0x1018", "1"});
  EXPECT_EQ(r.out, "305419896 (0x12345678)\n");
}

TEST(JoulectlDirect, sdo_write_then_read_back) {
  ScriptedNode node;
  auto r = joulectl({"sdo", "write", "5", "0x1017", "0", "u16", "1000"});
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(node.object(0x1017, 0), (std::vector<std::uint8_t>{0xE8, 0x03}));
  r = joulectl({"sdo", "read", "5", "0x1017", "0", "u16"});
  EXPECT_EQ(r.out, "1000 (0x03E8)\n");
}

TEST(JoulectlDirect, an_abort_exits_nonzero_with_its_code_and_name) {
  ScriptedNode node;
  auto r = joulectl({"sdo", "read", "5", "0x6000", "0"});
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.out,
              HasSubstr("node 5 0x6000:00: SDO abort 0x06020000: Object does not exist in the object dictionary"));
  r = joulectl({"sdo", "write", "5", "0x1017", "0", "u32", "1"});
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.out, HasSubstr("0x06070010"));
  r = joulectl({"--timeout", "100", "--retries", "0", "sdo", "read", "9", "0x1000", "0"});  // nobody is node 9
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.out, HasSubstr("SDO abort 0x05040000: SDO protocol timed out"));
  r = joulectl({"sdo", "write", "5", "0x1017", "0", "u16", "70000"});
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.out, HasSubstr("out of range 0..65535"));
}

TEST(JoulectlDirect, nmt_commands_reach_the_node_byte_exact) {
  ScriptedNode node;
  EXPECT_EQ(joulectl({"nmt", "start", "5"}).status, 0);
  EXPECT_EQ(joulectl({"nmt", "reset-comm", "all"}).status, 0);
  EXPECT_EQ(joulectl({"nmt", "preop", "5"}).status, 0);
  EXPECT_EQ(joulectl({"nmt", "jump", "5"}).status, 2);
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(node.nmt(), (std::vector<std::string>{"000#0105", "000#8200", "000#8005"}));
}

TEST(JoulectlDirect, scan_finds_the_node_with_its_identity) {
  ScriptedNode node;
  const auto r = joulectl({"scan", "--wait", "300"});
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_THAT(r.out, HasSubstr("5     0x00020192   402"));
  EXPECT_THAT(r.out, HasSubstr("0x12345678"));
  EXPECT_THAT(r.out, HasSubstr("0x0000002A"));
}

TEST(JoulectlDirect, watch_decodes_traffic_in_canopen_terms) {
  joule::testing::Subprocess watch({JOULECTL_EXE, "--iface", "vcan1", "watch", "--seconds", "60"});
  // watch binds some time after it starts: send SYNC until it shows one.
  std::string out;
  for (int attempt = 0; attempt < 100 && out.find("SYNC") == std::string::npos; ++attempt) {
    ASSERT_EQ(joule::testing::run({"cansend", "vcan1", "080#"}), 0);
    if (auto line = watch.read_line(100ms)) out += *line + "\n";
  }
  ASSERT_NE(out.find("SYNC"), std::string::npos) << "watch printed nothing";
  for (const char* f : {"000#0102", "702#05", "082#1186210000000000", "602#4000100000000000"}) {
    ASSERT_EQ(joule::testing::run({"cansend", "vcan1", f}), 0);
  }
  const std::vector<std::string> expected{"vcan1 000#0102", "NMT start node 2", "node 2 heartbeat operational",
                                          "EMCY node 2: EMCY 0x8611 Following error", "SDO node 2 <- upload 0x1000:00"};
  auto all_seen = [&] {
    for (const auto& e : expected) {
      if (out.find(e) == std::string::npos) return false;
    }
    return true;
  };
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  while (!all_seen() && std::chrono::steady_clock::now() < deadline) {
    if (auto line = watch.read_line(1s)) out += *line + "\n";
  }
  for (const auto& e : expected) EXPECT_THAT(out, HasSubstr(e));
}

}  // namespace
}  // namespace joule::canopen
