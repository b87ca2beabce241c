// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/candump_log.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <sstream>

namespace joule::canopen {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

std::vector<Frame> every_kind_of_frame() {
  std::vector<Frame> frames;
  const std::array<std::uint8_t, 8> bytes{0x01, 0x23, 0x45, 0x67, 0x89, 0xAB, 0xCD, 0xEF};
  for (std::size_t n = 0; n <= 8; ++n) {
    frames.push_back(Frame::data(0x123, std::span(bytes.data(), n)));
    frames.push_back(
        Frame::data(0x1ABCDEF0U + static_cast<std::uint32_t>(n), std::span(bytes.data(), n), IdFormat::kExtended));
    frames.push_back(Frame::remote(0x7FF, static_cast<std::uint8_t>(n)));
    frames.push_back(Frame::remote(0x00000042, static_cast<std::uint8_t>(n), IdFormat::kExtended));
  }
  frames.push_back(Frame::data(0x000, {}));
  frames.push_back(Frame::data(0x00000000, {}, IdFormat::kExtended));
  const std::array<std::uint8_t, 8> err{0, 0x20, 0, 0, 0, 0, 0x80, 0x10};
  frames.push_back(Frame::error(0x04 | 0x40, err));
  return frames;
}

TEST(CandumpLog, every_frame_kind_round_trips_through_a_log_line) {
  for (const Frame& frame : every_kind_of_frame()) {
    const LogEntry entry{Timestamp{1436509052s + 249713us}, "vcan0", frame};
    const std::string line = format_log_line(entry);
    EXPECT_EQ(parse_log_line(line), entry) << line;
    EXPECT_EQ(parse_frame(format_frame(frame)), frame) << format_frame(frame);
  }
}

TEST(CandumpLog, formats_like_candump) {
  const std::array<std::uint8_t, 4> b{0xDE, 0xAD, 0xBE, 0xEF};
  const LogEntry e{Timestamp{1436509052s + 249713us}, "vcan0", Frame::data(0x123, b)};
  EXPECT_EQ(format_log_line(e), "(1436509052.249713) vcan0 123#DEADBEEF");
  EXPECT_EQ(format_frame(Frame::remote(0x123, 0)), "123#R");
  EXPECT_EQ(format_frame(Frame::remote(0x123, 4)), "123#R4");
  EXPECT_EQ(format_frame(Frame::data(0x1F334455, b, IdFormat::kExtended)), "1F334455#DEADBEEF");
  const std::array<std::uint8_t, 8> err{0, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(format_frame(Frame::error(0x40, err)), "20000040#0000000000000000");
  EXPECT_EQ(format_log_line({Timestamp{5s + 7us}, "can0", Frame::data(1, {})}), "(0000000005.000007) can0 001#");
}

TEST(CandumpLog, parses_what_cansend_accepts) {
  EXPECT_EQ(parse_frame("123#de.ad.BE.ef"), parse_frame("123#DEADBEEF"));
  EXPECT_EQ(parse_frame("123#r"), Frame::remote(0x123, 0));
  EXPECT_EQ(parse_frame("12345678#"), Frame::data(0x12345678, {}, IdFormat::kExtended));
  EXPECT_TRUE(parse_frame("20000004#0004").is_error());
}

TEST(CandumpLog, accepts_a_direction_marker_and_fractional_digits) {
  const auto e = parse_log_line("(0000000001.5) can0 701#05 R");
  EXPECT_EQ(e.timestamp, Timestamp{1s + 500ms});
  EXPECT_EQ(e.frame, parse_frame("701#05"));
}

TEST(CandumpLog, malformed_lines_are_rejected_with_their_line_number) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"(1.000000) vcan0 123DEADBEEF", "no '#'"},
      {"(1.000000) vcan0 12#00", "3 (standard) or 8 (extended)"},
      {"(1.000000) vcan0 1234#00", "3 (standard) or 8 (extended)"},
      {"(1.000000) vcan0 800#00", "out of range 000-7FF"},
      {"(1.000000) vcan0 G23#00", "not hexadecimal"},
      {"(1.000000) vcan0 123#0", "pairs of hex digits"},
      {"(1.000000) vcan0 123#0Z", "pairs of hex digits"},
      {"(1.000000) vcan0 123#001122334455667788", "more than 8 bytes"},
      {"(1.000000) vcan0 123##100", "CAN FD"},
      {"(1.000000) vcan0 123#R9", "one digit 0-8"},
      {"(1.000000) vcan0 123#R12", "one digit 0-8"},
      {"(1.000000) vcan0 20000004#R", "cannot be a remote"},
      {"1.000000 vcan0 123#00", "timestamp"},
      {"(1,000000) vcan0 123#00", "timestamp"},
      {"(x.000000) vcan0 123#00", "timestamp"},
      {"(1.000000) vcan0", "expected"},
      {"(1.000000) vcan0 123#00 junk", "unexpected text"},
  };
  for (const auto& [text, expected] : cases) {
    std::istringstream in("(1.000000) vcan0 123#00\n\n" + text + "\n");
    try {
      read_log(in);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const LogParseError& e) {
      EXPECT_EQ(e.line(), 3U) << text;
      EXPECT_THAT(e.what(), HasSubstr("line 3: ")) << text;
      EXPECT_THAT(e.what(), HasSubstr(expected)) << text;
    }
  }
}

TEST(CandumpLog, a_whole_log_reads_back_what_was_written) {
  std::vector<LogEntry> entries;
  auto t = Timestamp{1700000000s};
  for (const Frame& f : every_kind_of_frame()) entries.push_back({t += 1ms, "can1", f});
  std::stringstream io;
  write_log(io, entries);
  EXPECT_EQ(read_log(io), entries);
}

}  // namespace
}  // namespace joule::canopen
