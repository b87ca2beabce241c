// SPDX-License-Identifier: Apache-2.0
// SDO server against the SDO client on a loopback bus: every transfer type and size in both
// directions, aborts with their codes, lost block segments repeated, and byte-exact answers.
#include "joule/canopen/slave/sdo_server.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <map>
#include <numeric>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/loopback_bus.hpp"
#include "joule/canopen/sdo_client.hpp"

namespace joule::canopen::slave {
namespace {

using namespace std::chrono_literals;
using Bytes = std::vector<std::uint8_t>;

struct MapDictionary final : ObjectDictionary {
  struct Entry {
    Bytes value;
    bool readable = true, writable = true;
    std::size_t fixed_size = 0;  // 0: any length
  };
  std::map<std::pair<std::uint16_t, std::uint8_t>, Entry> objects;
  std::error_code read(std::uint16_t i, std::uint8_t s, Bytes& out) override {
    const auto it = objects.find({i, s});
    if (it == objects.end()) return SdoAbort::kObjectDoesNotExist;
    if (!it->second.readable) return SdoAbort::kReadOfWriteOnly;
    out = it->second.value;
    return {};
  }
  std::error_code write(std::uint16_t i, std::uint8_t s, std::span<const std::uint8_t> data) override {
    const auto it = objects.find({i, s});
    if (it == objects.end()) return SdoAbort::kObjectDoesNotExist;
    if (!it->second.writable) return SdoAbort::kWriteOfReadOnly;
    if (it->second.fixed_size != 0 && data.size() != it->second.fixed_size) return SdoAbort::kLengthMismatch;
    it->second.value.assign(data.begin(), data.end());
    return {};
  }
};

class SdoServerTest : public ::testing::Test {
 protected:
  LoopbackNetwork net;
  std::unique_ptr<LoopbackBus> client_bus = net.connect("client");
  std::unique_ptr<LoopbackBus> server_bus = net.connect("server");
  MapDictionary od;
  SdoServer server{*server_bus, 2, od};
  SdoClient client{*client_bus, 2};
  SdoClient::TimePoint t{};
  // Drops the frames this returns true for, once each, on their way to the server or client.
  std::function<bool(const Frame&, bool to_server)> drop = [](const Frame&, bool) { return false; };

  void pump() {
    ReceivedFrame r;
    std::error_code ec;
    for (int i = 0; i < 100000; ++i) {
      bool any = false;
      while (server_bus->receive(r, ec)) {
        any = true;
        if (!drop(r.frame, true)) server.on_frame(r.frame, t);
      }
      while (client_bus->receive(r, ec)) {
        any = true;
        if (!drop(r.frame, false)) client.on_frame(r.frame, t);
      }
      if (!any) return;
    }
  }
  static Bytes bytes(std::size_t n) {
    Bytes v(n);
    std::iota(v.begin(), v.end(), std::uint8_t{7});
    return v;
  }
};

TEST_F(SdoServerTest, every_size_round_trips_in_every_mode_and_direction) {
  for (SdoMode mode : {SdoMode::kSegmented, SdoMode::kBlock}) {
    for (std::size_t n : std::initializer_list<std::size_t>{0, 1, 3, 4, 5, 7, 8, 13, 14, 100, 889, 890, 5000}) {
      const Bytes data = bytes(n);
      od.objects[{0x2000, 1}] = {data};
      ASSERT_FALSE(client.start_upload(0x2000, 1, t, mode));
      pump();
      ASSERT_FALSE(client.busy()) << n;
      ASSERT_FALSE(client.result()) << n << " " << client.result().message();
      EXPECT_EQ(client.data(), data) << "upload of " << n;
      od.objects[{0x2001, 0}] = {};
      ASSERT_FALSE(client.start_download(0x2001, 0, data, t, mode));
      pump();
      ASSERT_FALSE(client.result()) << n << " " << client.result().message();
      EXPECT_EQ((od.objects[{0x2001, 0}].value), data) << "download of " << n;
      EXPECT_FALSE(server.busy());
    }
  }
  EXPECT_EQ(server.stats().aborted_locally, 0U);
}

TEST_F(SdoServerTest, answers_the_device_type_upload_byte_exact) {
  od.objects[{0x1000, 0}] = {{0x92, 0x01, 0x02, 0x00}, true, false};
  server.on_frame(parse_frame("602#4000100000000000"), t);
  ReceivedFrame r;
  std::error_code ec;
  ASSERT_TRUE(client_bus->receive(r, ec));
  EXPECT_EQ(format_frame(r.frame), "582#4300100092010200");
  server.on_frame(parse_frame("602#4000200000000000"), t);
  ASSERT_TRUE(client_bus->receive(r, ec));
  EXPECT_EQ(format_frame(r.frame), "582#8000200000000206");
}

TEST_F(SdoServerTest, access_and_length_errors_reach_the_client_as_their_abort_codes) {
  od.objects[{0x1000, 0}] = {{0x92, 0x01, 0x02, 0x00}, true, false};
  od.objects[{0x1017, 0}] = {{0, 0}, true, true, 2};
  od.objects[{0x2100, 0}] = {{}, false, true};
  const Bytes four{1, 2, 3, 4};
  struct Case {
    std::function<std::error_code()> start;
    SdoAbort expected;
  };
  const std::vector<Case> cases{
      {[&] { return client.start_download(0x1000, 0, four, t); }, SdoAbort::kWriteOfReadOnly},
      {[&] { return client.start_download(0x1017, 0, four, t); }, SdoAbort::kLengthMismatch},
      {[&] { return client.start_upload(0x2100, 0, t); }, SdoAbort::kReadOfWriteOnly},
      {[&] { return client.start_upload(0x3000, 0, t, SdoMode::kBlock); }, SdoAbort::kObjectDoesNotExist},
      {[&] { return client.start_download(0x1000, 0, bytes(200), t, SdoMode::kBlock); }, SdoAbort::kWriteOfReadOnly},
  };
  for (const Case& c : cases) {
    ASSERT_FALSE(c.start());
    pump();
    EXPECT_EQ(client.result(), c.expected) << client.result().message();
    EXPECT_TRUE(client.aborted_by_server());
  }
}

TEST_F(SdoServerTest, a_lost_block_download_segment_is_repeated) {
  od.objects[{0x2001, 0}] = {};
  bool dropped = false;
  drop = [&](const Frame& f, bool to_server) {
    if (to_server && !dropped && f.id() == 0x602 && f[0] == 0x05 && server.busy()) return dropped = true;
    return false;
  };
  const Bytes data = bytes(300);
  ASSERT_FALSE(client.start_download(0x2001, 0, data, t, SdoMode::kBlock));
  pump();
  EXPECT_TRUE(dropped);
  ASSERT_FALSE(client.result()) << client.result().message();
  EXPECT_EQ((od.objects[{0x2001, 0}].value), data);
}

TEST_F(SdoServerTest, a_lost_block_upload_segment_is_repeated) {
  const Bytes data = bytes(300);
  od.objects[{0x2000, 0}] = {data};
  bool dropped = false;
  drop = [&](const Frame& f, bool to_server) {
    if (!to_server && !dropped && f.id() == 0x582 && f[0] == 0x03 && client.busy()) return dropped = true;
    return false;
  };
  ASSERT_FALSE(client.start_upload(0x2000, 0, t, SdoMode::kBlock));
  pump();
  EXPECT_TRUE(dropped);
  ASSERT_FALSE(client.result()) << client.result().message();
  EXPECT_EQ(client.data(), data);
}

TEST_F(SdoServerTest, a_client_that_goes_silent_is_aborted_after_the_timeout) {
  server.on_frame(parse_frame("602#2100200164000000"), t);  // segmented download of 100 bytes
  EXPECT_TRUE(server.busy());
  server.poll(t + 999ms);
  EXPECT_TRUE(server.busy());
  server.poll(t + 1000ms);
  EXPECT_FALSE(server.busy());
  ReceivedFrame r;
  std::error_code ec;
  ASSERT_TRUE(client_bus->receive(r, ec));  // the initiate answer
  ASSERT_TRUE(client_bus->receive(r, ec));
  EXPECT_EQ(format_frame(r.frame), "582#8000200100000405");
}

TEST_F(SdoServerTest, bad_requests_are_refused_not_fatal) {
  server.on_frame(parse_frame("602#4000"), t);  // DLC 2
  EXPECT_EQ(server.stats().bad_frames, 1U);
  server.on_frame(parse_frame("602#E000100000000000"), t);
  server.on_frame(parse_frame("602#6000000000000000"), t);  // a segment with no transfer
  ReceivedFrame r;
  std::error_code ec;
  ASSERT_TRUE(client_bus->receive(r, ec));
  EXPECT_EQ(format_frame(r.frame), "582#8000100001000405");
  ASSERT_TRUE(client_bus->receive(r, ec));
  EXPECT_EQ(r.frame[0], 0x80);
  EXPECT_FALSE(server.on_frame(parse_frame("603#4000100000000000"), t));
}

}  // namespace
}  // namespace joule::canopen::slave
