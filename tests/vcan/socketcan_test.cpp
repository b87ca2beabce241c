// SPDX-License-Identifier: Apache-2.0
// SocketCanBus on real SocketCAN (vcan0, vcan1), against itself and against can-utils.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "subprocess.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;
using joule::testing::Subprocess;

std::optional<ReceivedFrame> receive_within(Bus& bus, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::error_code ec;
  ReceivedFrame r;
  while (std::chrono::steady_clock::now() < deadline) {
    if (bus.receive(r, ec)) return r;
    EXPECT_FALSE(ec) << ec.message();
    bus.wait(10ms, ec);
  }
  return std::nullopt;
}

TEST(SocketCanBus, two_endpoints_exchange_every_frame_kind) {
  SocketCanBus a("vcan0");
  SocketCanBus b("vcan0");
  const std::array filter{Filter::standard(0x321), Filter::extended(0x1BADCAFE)};
  ASSERT_FALSE(b.set_filters(filter));
  const std::array<std::uint8_t, 8> bytes{1, 2, 3, 4, 5, 6, 7, 8};
  const std::vector<Frame> frames{Frame::data(0x321, bytes), Frame::data(0x321, {}), Frame::remote(0x321, 2),
                                  Frame::data(0x1BADCAFE, std::span(bytes.data(), 3), IdFormat::kExtended),
                                  Frame::remote(0x1BADCAFE, 0, IdFormat::kExtended)};
  const auto before = std::chrono::system_clock::now();
  for (const Frame& f : frames) ASSERT_FALSE(a.send(f));
  for (const Frame& f : frames) {
    const auto got = receive_within(b, 5s);
    ASSERT_TRUE(got) << "missing " << to_string(f);
    EXPECT_EQ(got->frame, f);
    EXPECT_GE(got->timestamp, before - 1s);  // a kernel timestamp, not a zero
  }
  ReceivedFrame r;
  std::error_code ec;
  EXPECT_FALSE(a.receive(r, ec)) << "own frames must not come back by default";
  EXPECT_EQ(a.stats().tx_frames, frames.size());
  EXPECT_EQ(b.stats().rx_frames, frames.size());
}

TEST(SocketCanBus, a_frame_from_cansend_is_received_and_decoded) {
  SocketCanBus bus("vcan0");
  const std::array filter{Filter::standard(0x123)};
  ASSERT_FALSE(bus.set_filters(filter));
  ASSERT_EQ(joule::testing::run({"cansend", "vcan0", "123#DEADBEEF"}), 0);
  const auto got = receive_within(bus, 5s);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->frame, parse_frame("123#DEADBEEF"));
  EXPECT_EQ(to_string(got->frame), "123 [4] DE AD BE EF");
}

TEST(SocketCanBus, candump_prints_our_frames_in_a_line_that_parses_back) {
  SocketCanBus bus("vcan0");
  const std::vector<Frame> frames{parse_frame("2A5#0102030405060708"), parse_frame("2A5#R3"),
                                  parse_frame("12ABCDEF#C0FFEE"), parse_frame("2A5#")};
  for (const Frame& frame : frames) {
    Subprocess candump({"candump", "-L", "vcan0,2A5:7FF,12ABCDEF:1FFFFFFF", "-n", "1"});
    // candump binds some time after it starts: send until it has seen one.
    std::optional<std::string> line;
    for (int attempt = 0; attempt < 100 && !line; ++attempt) {
      ASSERT_FALSE(bus.send(frame));
      line = candump.read_line(100ms);
    }
    ASSERT_TRUE(line) << "candump printed nothing for " << to_string(frame);
    std::printf("candump -L: %s\n", line->c_str());
    const LogEntry entry = parse_log_line(*line);
    EXPECT_EQ(entry.interface, "vcan0");
    EXPECT_EQ(entry.frame, frame) << *line;
    EXPECT_EQ(format_log_line(entry), *line);
    EXPECT_EQ(candump.wait(5s), 0);
  }
}

TEST(SocketCanBus, a_burst_of_10000_frames_arrives_complete_and_in_order) {
  constexpr std::uint32_t kCount = 10'000;
  SocketCanOptions options;
  options.receive_buffer_bytes = 32 << 20;  // the whole burst fits even if the reader is descheduled
  SocketCanBus rx("vcan0", options);
  SocketCanBus tx("vcan0");
  const std::array filter{Filter::standard(0x555)};
  ASSERT_FALSE(rx.set_filters(filter));

  std::vector<std::uint32_t> received;
  received.reserve(kCount);
  std::thread reader([&] {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    ReceivedFrame r;
    std::error_code ec;
    while (received.size() < kCount && std::chrono::steady_clock::now() < deadline) {
      if (rx.receive(r, ec)) {
        const auto p = r.frame.payload();
        received.push_back(std::uint32_t{p[0]} << 24 | std::uint32_t{p[1]} << 16 | std::uint32_t{p[2]} << 8 | p[3]);
      } else {
        rx.wait(10ms, ec);
      }
    }
  });
  const auto start = std::chrono::steady_clock::now();
  for (std::uint32_t i = 0; i < kCount; ++i) {
    const std::array<std::uint8_t, 8> b{static_cast<std::uint8_t>(i >> 24),
                                        static_cast<std::uint8_t>(i >> 16),
                                        static_cast<std::uint8_t>(i >> 8),
                                        static_cast<std::uint8_t>(i),
                                        0xA5,
                                        0x5A,
                                        0,
                                        0};
    ASSERT_FALSE(tx.send(Frame::data(0x555, b))) << "frame " << i;
  }
  reader.join();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("burst: %zu of %u frames received in %.3f s (%.0f frames/s), tx retries %llu, rx dropped %llu\n",
              received.size(), kCount, seconds, static_cast<double>(received.size()) / seconds,
              static_cast<unsigned long long>(tx.stats().tx_retries),
              static_cast<unsigned long long>(rx.stats().rx_dropped));
  ASSERT_EQ(received.size(), kCount);
  for (std::uint32_t i = 0; i < kCount; ++i) ASSERT_EQ(received[i], i) << "out of order at " << i;
  EXPECT_EQ(rx.stats().rx_dropped, 0U);
  EXPECT_EQ(tx.stats().tx_failed, 0U);
}

TEST(SocketCanBus, interfaces_are_separate_buses) {
  SocketCanBus on0("vcan0");
  SocketCanBus on1("vcan1");
  SocketCanBus listener1("vcan1");
  const std::array filter{Filter::standard(0x6AA)};
  ASSERT_FALSE(listener1.set_filters(filter));
  ASSERT_FALSE(on0.send(parse_frame("6AA#00")));
  ASSERT_FALSE(on1.send(parse_frame("6AA#01")));
  const auto got = receive_within(listener1, 5s);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->frame, parse_frame("6AA#01"));
  EXPECT_FALSE(receive_within(listener1, 200ms));
}

TEST(SocketCanBus, binding_to_a_missing_interface_names_it) {
  try {
    SocketCanBus bus("nocan7");
    FAIL() << "opened a bus on an interface that does not exist";
  } catch (const std::system_error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("'nocan7'"));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("does not exist"));
  }
  EXPECT_THROW(SocketCanBus("an-interface-name-too-long"), std::system_error);
  EXPECT_THROW(SocketCanBus("lo"), std::system_error);  // not a CAN interface
}

}  // namespace
}  // namespace joule::canopen
