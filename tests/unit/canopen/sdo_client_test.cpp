// SPDX-License-Identifier: Apache-2.0
// SDO client, byte for byte against a scripted server (CiA 301, 7.2.4.3). Frames are written in
// candump notation: what the client sends on 0x602, what the server answers on 0x582.
#include "joule/canopen/sdo_client.hpp"

#include <gtest/gtest.h>

#include <numeric>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;

class SdoClientTest : public ::testing::Test {
 protected:
  LoopbackNetwork net;
  std::unique_ptr<LoopbackBus> master = net.connect("master");
  std::unique_ptr<LoopbackBus> server = net.connect("server");
  SdoClient::TimePoint t{};
  SdoConfig config{};
  SdoClient client{*master, 2, config};

  // The next frame the client put on the bus, in candump notation.
  std::string sent() {
    ReceivedFrame r;
    std::error_code ec;
    return server->receive(r, ec) ? format_frame(r.frame) : "(nothing)";
  }
  void reply(const std::string& frame) { EXPECT_TRUE(client.on_frame(parse_frame(frame), t)); }
  std::vector<std::uint8_t> bytes(std::size_t n) {
    std::vector<std::uint8_t> v(n);
    std::iota(v.begin(), v.end(), std::uint8_t{1});
    return v;
  }
};

TEST(SdoBlockCrc, is_crc16_xmodem) {
  const std::string check = "123456789";
  EXPECT_EQ(sdo_block_crc(std::span(reinterpret_cast<const std::uint8_t*>(check.data()), check.size())), 0x31C3);
  EXPECT_EQ(sdo_block_crc({}), 0x0000);
}

TEST(SdoAbortCodes, have_the_standards_names) {
  EXPECT_EQ(to_string(SdoAbort::kObjectDoesNotExist),
            "SDO abort 0x06020000: Object does not exist in the object dictionary");
  EXPECT_EQ(std::error_code(SdoAbort::kToggleBitNotAlternated).message(),
            "SDO abort 0x05030000: Toggle bit not alternated");
  EXPECT_STREQ(description(static_cast<SdoAbort>(0x12345678)), "Unknown SDO abort code");
}

TEST_F(SdoClientTest, expedited_upload_of_the_device_type) {
  ASSERT_FALSE(client.start_upload(0x1000, 0, t));
  EXPECT_EQ(sent(), "602#4000100000000000");
  reply("582#4300100092010200");
  EXPECT_FALSE(client.busy());
  EXPECT_FALSE(client.result());
  EXPECT_EQ(client.data(), (std::vector<std::uint8_t>{0x92, 0x01, 0x02, 0x00}));
}

TEST_F(SdoClientTest, expedited_upload_honours_the_size_bits) {
  ASSERT_FALSE(client.start_upload(0x1001, 0, t));
  EXPECT_EQ(sent(), "602#4001100000000000");
  reply("582#4F01100005000000");  // n = 3: one byte
  EXPECT_EQ(client.data(), (std::vector<std::uint8_t>{0x05}));
  ASSERT_FALSE(client.start_upload(0x6041, 0, t));
  EXPECT_EQ(sent(), "602#4041600000000000");
  reply("582#4B41600037060000");  // n = 2: two bytes
  EXPECT_EQ(client.data(), (std::vector<std::uint8_t>{0x37, 0x06}));
}

TEST_F(SdoClientTest, segmented_upload_alternates_the_toggle_bit) {
  ASSERT_FALSE(client.start_upload(0x1008, 0, t));
  EXPECT_EQ(sent(), "602#4008100000000000");
  reply("582#410810000C000000");  // segmented, 12 bytes
  EXPECT_EQ(sent(), "602#6000000000000000");
  reply("582#006A6F756C652D76");  // t=0: "joule-v"
  EXPECT_EQ(sent(), "602#7000000000000000");
  reply("582#1564726976650000");  // t=1, n=2, c=1: "drive"
  EXPECT_FALSE(client.busy());
  ASSERT_FALSE(client.result());
  EXPECT_EQ(std::string(client.data().begin(), client.data().end()), "joule-vdrive");
}

TEST_F(SdoClientTest, a_repeated_toggle_bit_aborts_with_its_code) {
  ASSERT_FALSE(client.start_upload(0x1008, 0, t));
  sent();
  reply("582#4108100014000000");
  sent();
  reply("582#1061626364656667");  // t=1 where t=0 was due
  EXPECT_EQ(sent(), "602#8008100000000305");
  EXPECT_EQ(client.result(), SdoAbort::kToggleBitNotAlternated);
  EXPECT_FALSE(client.aborted_by_server());
}

TEST_F(SdoClientTest, segmented_upload_longer_than_indicated_is_refused) {
  ASSERT_FALSE(client.start_upload(0x1008, 0, t));
  sent();
  reply("582#4108100003000000");
  sent();
  reply("582#0061626364656667");
  EXPECT_EQ(client.result(), SdoAbort::kLengthTooHigh);
  EXPECT_EQ(sent(), "602#8008100012000706");
}

TEST_F(SdoClientTest, expedited_download) {
  const std::vector<std::uint8_t> ms{0xE8, 0x03};
  ASSERT_FALSE(client.start_download(0x1017, 0, ms, t));
  EXPECT_EQ(sent(), "602#2B171000E8030000");
  reply("582#6017100000000000");
  EXPECT_FALSE(client.busy());
  EXPECT_FALSE(client.result());
}

TEST_F(SdoClientTest, segmented_download) {
  const auto data = bytes(10);
  ASSERT_FALSE(client.start_download(0x2000, 1, data, t, SdoMode::kSegmented));
  EXPECT_EQ(sent(), "602#210020010A000000");
  reply("582#6000200100000000");
  EXPECT_EQ(sent(), "602#0001020304050607");
  reply("582#2000000000000000");
  EXPECT_EQ(sent(), "602#1908090A00000000");  // t=1, n=4, c=1
  reply("582#3000000000000000");
  EXPECT_FALSE(client.busy());
  EXPECT_FALSE(client.result());
}

TEST_F(SdoClientTest, a_server_abort_ends_the_transfer_with_its_name) {
  ASSERT_FALSE(client.start_upload(0x1234, 5, t));
  sent();
  reply("582#8034120500000206");
  EXPECT_EQ(client.result(), SdoAbort::kObjectDoesNotExist);
  EXPECT_TRUE(client.aborted_by_server());
  EXPECT_EQ(sent(), "(nothing)");
  EXPECT_EQ(client.stats().aborted_by_server, 1U);
}

TEST_F(SdoClientTest, an_unanswered_request_is_retried_then_times_out) {
  SdoClient c(*master, 2, SdoConfig{100ms, 1, 127, 64});
  ASSERT_FALSE(c.start_upload(0x1000, 0, t));
  EXPECT_EQ(sent(), "602#4000100000000000");
  c.poll(t + 99ms);
  EXPECT_EQ(sent(), "(nothing)");
  c.poll(t + 100ms);
  EXPECT_EQ(sent(), "602#4000100000000000");
  EXPECT_EQ(c.stats().retries, 1U);
  c.poll(t + 200ms);
  EXPECT_EQ(sent(), "602#8000100000000405");
  EXPECT_EQ(c.result(), SdoAbort::kProtocolTimedOut);
  EXPECT_FALSE(c.busy());
}

TEST_F(SdoClientTest, block_download_with_crc) {
  const auto data = bytes(20);
  ASSERT_FALSE(client.start_download(0x2001, 0, data, t, SdoMode::kBlock));
  EXPECT_EQ(sent(), "602#C601200014000000");
  reply("582#A401200004000000");  // CRC supported, blksize 4
  EXPECT_EQ(sent(), "602#0101020304050607");
  EXPECT_EQ(sent(), "602#0208090A0B0C0D0E");
  EXPECT_EQ(sent(), "602#830F101112131400");  // last: c=1, seqno 3, 6 bytes
  reply("582#A2037F0000000000");
  const std::uint16_t crc = sdo_block_crc(data);
  char expected[32];
  std::snprintf(expected, sizeof expected, "602#C5%02X%02X0000000000", crc & 0xFF, crc >> 8);  // n = 1
  EXPECT_EQ(sent(), expected);
  reply("582#A100000000000000");
  EXPECT_FALSE(client.busy());
  EXPECT_FALSE(client.result());
}

TEST_F(SdoClientTest, block_download_repeats_what_the_server_did_not_acknowledge) {
  const auto data = bytes(20);
  ASSERT_FALSE(client.start_download(0x2001, 0, data, t, SdoMode::kBlock));
  sent();
  reply("582#A001200003000000");  // no CRC, blksize 3
  sent();
  sent();
  sent();
  reply("582#A201030000000000");  // only segment 1 arrived
  EXPECT_EQ(sent(), "602#0108090A0B0C0D0E");
  EXPECT_EQ(sent(), "602#820F101112131400");
  reply("582#A202030000000000");
  EXPECT_EQ(sent(), "602#C500000000000000");  // no CRC: zero
  reply("582#A100000000000000");
  EXPECT_FALSE(client.result());
}

TEST_F(SdoClientTest, block_download_refuses_a_bad_block_size_and_sequence) {
  ASSERT_FALSE(client.start_download(0x2001, 0, bytes(20), t, SdoMode::kBlock));
  sent();
  reply("582#A401200000000000");  // blksize 0
  EXPECT_EQ(client.result(), SdoAbort::kInvalidBlockSize);
  EXPECT_EQ(sent(), "602#8001200002000405");
  ASSERT_FALSE(client.start_download(0x2001, 0, bytes(20), t, SdoMode::kBlock));
  sent();
  reply("582#A401200002000000");
  sent();
  sent();
  reply("582#A2057F0000000000");  // acknowledges segments never sent
  EXPECT_EQ(client.result(), SdoAbort::kInvalidSequenceNumber);
}

TEST_F(SdoClientTest, block_upload_with_crc) {
  const auto data = bytes(20);
  ASSERT_FALSE(client.start_upload(0x2002, 0, t, SdoMode::kBlock));
  EXPECT_EQ(sent(), "602#A40220007F000000");  // blksize 127, no protocol switch
  reply("582#C602200014000000");              // CRC, size 20
  EXPECT_EQ(sent(), "602#A300000000000000");
  reply("582#0101020304050607");
  reply("582#0208090A0B0C0D0E");
  reply("582#830F101112131400");
  EXPECT_EQ(sent(), "602#A2037F0000000000");
  const std::uint16_t crc = sdo_block_crc(data);
  char end[32];
  std::snprintf(end, sizeof end, "582#C5%02X%02X0000000000", crc & 0xFF, crc >> 8);
  reply(end);
  EXPECT_EQ(sent(), "602#A100000000000000");
  EXPECT_FALSE(client.busy());
  ASSERT_FALSE(client.result());
  EXPECT_EQ(client.data(), data);
}

TEST_F(SdoClientTest, block_upload_acknowledges_the_last_segment_in_sequence) {
  SdoClient c(*master, 2, SdoConfig{1000ms, 1, 3, 64});
  ASSERT_FALSE(c.start_upload(0x2002, 0, t, SdoMode::kBlock));
  EXPECT_EQ(sent(), "602#A402200003000000");
  auto feed = [&](const char* f) { c.on_frame(parse_frame(f), t); };
  feed("582#C202200011000000");  // no CRC, size 17
  sent();
  feed("582#0101020304050607");
  feed("582#0315161718191A1B");  // segment 2 lost; 3 ends the block
  EXPECT_EQ(sent(), "602#A201030000000000");
  feed("582#0108090A0B0C0D0E");
  feed("582#820F101112000000");  // last, 3 bytes of data
  EXPECT_EQ(sent(), "602#A202030000000000");
  feed("582#D100000000000000");  // n = 4: four bytes of the last segment are padding
  EXPECT_EQ(sent(), "602#A100000000000000");
  ASSERT_FALSE(c.result());
  EXPECT_EQ(c.data(), bytes(17));
}

TEST_F(SdoClientTest, block_upload_detects_a_crc_error) {
  ASSERT_FALSE(client.start_upload(0x2002, 0, t, SdoMode::kBlock));
  sent();
  reply("582#C602200007000000");
  sent();
  reply("582#8101020304050607");
  EXPECT_EQ(sent(), "602#A2017F0000000000");
  reply("582#C1BEEF0000000000");
  EXPECT_EQ(client.result(), SdoAbort::kCrcError);
  EXPECT_EQ(sent(), "602#8002200004000405");
}

TEST_F(SdoClientTest, bad_frames_never_crash_and_are_counted) {
  EXPECT_TRUE(client.on_frame(parse_frame("582#4300100092010200"), t));   // nothing running
  EXPECT_FALSE(client.on_frame(parse_frame("583#4300100092010200"), t));  // another node's
  ASSERT_FALSE(client.start_upload(0x1000, 0, t));
  sent();
  EXPECT_TRUE(client.on_frame(parse_frame("582#43001000"), t));  // DLC 4
  EXPECT_EQ(client.stats().bad_frames, 2U);
  EXPECT_TRUE(client.busy());
  reply("582#E000100000000000");  // no such command specifier
  EXPECT_EQ(client.result(), SdoAbort::kInvalidCommandSpecifier);
  EXPECT_EQ(sent(), "602#8000100001000405");
}

// A starved server answers a transfer that already timed out: its late segment, or its late
// initiate answer for another object, reaches the next transfer while it waits for its own
// initiate answer. Ignored and counted, not taken for a protocol error (loaded user-mode-linux
// turned a late segment into "command specifier not valid" for the next read); the transfer
// still ends at its own timeout, which the stale frames do not extend.
TEST_F(SdoClientTest, a_late_answer_of_an_earlier_transfer_is_ignored_not_an_abort) {
  ASSERT_FALSE(client.start_upload(0x1000, 0, t));
  sent();
  reply("582#4318100001000000");  // the initiate answer for 0x1018:1
  reply("582#00C0FFEE00000000");  // an upload segment
  EXPECT_TRUE(client.busy());
  EXPECT_EQ(client.stats().bad_frames, 2U);
  EXPECT_EQ(sent(), "(nothing)");  // no abort
  reply("582#4300100092010200");   // its own answer
  EXPECT_FALSE(client.busy());
  EXPECT_EQ(client.result(), std::error_code{});
  ASSERT_FALSE(client.start_download(0x1017, 0, std::vector<std::uint8_t>{0x64, 0x00}, t));
  sent();
  reply("582#2000000000000000");  // a download segment acknowledged: stale
  reply("582#6018100000000000");  // a download of 0x1018 acknowledged: stale
  EXPECT_TRUE(client.busy());
  reply("582#6017100000000000");
  EXPECT_EQ(client.result(), std::error_code{});
  // Stale frames are no progress: the timeout counts from the request.
  ASSERT_FALSE(client.start_upload(0x1000, 0, t));
  sent();
  for (int i = 0; i < 30; ++i) {  // 2.7 s of stale segments, against 1 s, a retry and 1 s
    t += std::chrono::milliseconds{90};
    reply("582#00C0FFEE00000000");
    client.poll(t);
  }
  EXPECT_FALSE(client.busy());
  EXPECT_EQ(client.result(), SdoAbort::kProtocolTimedOut);
}

TEST_F(SdoClientTest, one_transfer_per_server_at_a_time_but_nodes_in_parallel) {
  ASSERT_FALSE(client.start_upload(0x1000, 0, t));
  EXPECT_EQ(client.start_upload(0x1018, 1, t), std::errc::device_or_resource_busy);
  SdoClient other(*master, 3);
  ASSERT_FALSE(other.start_upload(0x1018, 1, t));
  EXPECT_EQ(sent(), "602#4000100000000000");
  EXPECT_EQ(sent(), "603#4018100100000000");
  EXPECT_FALSE(other.on_frame(parse_frame("582#4300100092010200"), t));
  EXPECT_TRUE(client.on_frame(parse_frame("582#4300100092010200"), t));
  EXPECT_TRUE(other.on_frame(parse_frame("583#4318100178563412"), t));
  EXPECT_EQ(other.data(), (std::vector<std::uint8_t>{0x78, 0x56, 0x34, 0x12}));
  EXPECT_FALSE(client.busy());
}

TEST_F(SdoClientTest, auto_mode_uses_block_transfer_for_large_downloads) {
  ASSERT_FALSE(client.start_download(0x2003, 0, bytes(65), t));
  EXPECT_EQ(sent(), "602#C603200041000000");
  client.abort(SdoAbort::kDataNotTransferred);
  EXPECT_EQ(sent(), "602#8003200020000008");
  ASSERT_FALSE(client.start_download(0x2003, 0, bytes(64), t));
  EXPECT_EQ(sent(), "602#2103200040000000");
}

}  // namespace
}  // namespace joule::canopen
