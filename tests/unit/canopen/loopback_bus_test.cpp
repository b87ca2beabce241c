// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/loopback_bus.hpp"

#include <poll.h>

#include <gtest/gtest.h>

#include <array>

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;

Frame numbered(std::uint32_t n) {
  const std::array<std::uint8_t, 4> b{static_cast<std::uint8_t>(n >> 24), static_cast<std::uint8_t>(n >> 16),
                                      static_cast<std::uint8_t>(n >> 8), static_cast<std::uint8_t>(n)};
  return Frame::data(0x100 + (n % 0x100), b);
}

std::vector<Frame> drain(Bus& bus) {
  std::vector<Frame> out;
  ReceivedFrame r;
  std::error_code ec;
  while (bus.receive(r, ec)) out.push_back(r.frame);
  EXPECT_FALSE(ec);
  return out;
}

TEST(LoopbackBus, delivers_in_order_to_every_other_endpoint_but_not_the_sender) {
  LoopbackNetwork net;
  auto a = net.connect("a");
  auto b = net.connect("b");
  auto c = net.connect("c");
  std::vector<Frame> sent;
  for (std::uint32_t i = 0; i < 500; ++i) {
    sent.push_back(numbered(i));
    ASSERT_FALSE(a->send(sent.back()));
    if (i % 7 == 0) {
      ASSERT_FALSE(b->send(numbered(1000 + i)));  // interleaved traffic from b
    }
  }
  std::vector<Frame> from_a_at_c;
  for (const Frame& f : drain(*c)) {
    if (f.payload()[2] < 3) {
      from_a_at_c.push_back(f);  // frames numbered below 768 come from a
    }
  }
  EXPECT_EQ(drain(*b), sent);
  EXPECT_EQ(from_a_at_c, sent);
  EXPECT_EQ(drain(*a).size(), 72U);  // only b's frames
  EXPECT_EQ(a->stats().tx_frames, 500U);
  EXPECT_EQ(b->stats().rx_frames, 500U);
}

TEST(LoopbackBus, stamps_frames_with_the_injected_clock) {
  Timestamp now{10s};
  LoopbackNetwork net([&] { return now; });
  auto a = net.connect();
  auto b = net.connect();
  ASSERT_FALSE(a->send(numbered(1)));
  now += 250us;
  ASSERT_FALSE(a->send(numbered(2)));
  ReceivedFrame r;
  std::error_code ec;
  ASSERT_TRUE(b->receive(r, ec));
  EXPECT_EQ(r.timestamp, Timestamp{10s});
  ASSERT_TRUE(b->receive(r, ec));
  EXPECT_EQ(r.timestamp, Timestamp{10s + 250us});
}

TEST(LoopbackBus, filters_select_like_the_kernel) {
  LoopbackNetwork net;
  auto tx = net.connect();
  auto rx = net.connect();
  const std::array filters{Filter::standard(0x580, 0x780), Filter::extended(0x18FF0000, 0x1FFF0000)};
  ASSERT_FALSE(rx->set_filters(filters));
  ASSERT_FALSE(tx->send(Frame::data(0x582, {})));                       // SDO response of node 2
  ASSERT_FALSE(tx->send(Frame::data(0x602, {})));                       // not selected
  ASSERT_FALSE(tx->send(Frame::data(0x582, {}, IdFormat::kExtended)));  // wrong format
  ASSERT_FALSE(tx->send(Frame::data(0x18FF1234, {}, IdFormat::kExtended)));
  ASSERT_FALSE(tx->send(Frame::remote(0x5FF, 0)));
  const auto got = drain(*rx);
  ASSERT_EQ(got.size(), 3U);
  EXPECT_EQ(got[0].id(), 0x582U);
  EXPECT_EQ(got[1].id(), 0x18FF1234U);
  EXPECT_TRUE(got[2].is_remote());

  Filter not_sync = Filter::standard(0x080);
  not_sync.invert = true;
  EXPECT_TRUE(matches(not_sync, Frame::data(0x081, {})));
  EXPECT_FALSE(matches(not_sync, Frame::data(0x080, {})));
  ASSERT_FALSE(rx->set_filters({}));
  ASSERT_FALSE(tx->send(Frame::data(0x582, {})));
  EXPECT_TRUE(drain(*rx).empty());
}

TEST(LoopbackBus, error_frames_reach_everyone_unless_turned_off) {
  LoopbackNetwork net;
  auto a = net.connect();
  auto b = net.connect();
  ASSERT_FALSE(b->set_error_frames(false));
  const std::array<std::uint8_t, 8> d{};
  net.inject(Frame::error(0x40, d));  // bus-off
  const auto got = drain(*a);
  ASSERT_EQ(got.size(), 1U);
  EXPECT_TRUE(got[0].is_error());
  EXPECT_EQ(a->stats().bus_off, 1U);
  EXPECT_TRUE(drain(*b).empty());
}

TEST(LoopbackBus, wait_and_native_handle_signal_pending_frames) {
  LoopbackNetwork net;
  auto a = net.connect();
  auto b = net.connect();
  std::error_code ec;
  EXPECT_FALSE(b->wait(1ms, ec));
  pollfd pfd{b->native_handle(), POLLIN, 0};
  EXPECT_EQ(::poll(&pfd, 1, 0), 0);
  ASSERT_FALSE(a->send(numbered(1)));
  EXPECT_TRUE(b->wait(0ns, ec));
  EXPECT_EQ(::poll(&pfd, 1, 0), 1);
  EXPECT_EQ(b->pending(), 1U);
  drain(*b);
  EXPECT_EQ(::poll(&pfd, 1, 0), 0);
}

TEST(LoopbackBus, an_endpoint_can_leave_the_network) {
  LoopbackNetwork net;
  auto a = net.connect();
  { auto b = net.connect(); }
  EXPECT_FALSE(a->send(numbered(1)));
}

}  // namespace
}  // namespace joule::canopen
