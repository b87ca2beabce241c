// SPDX-License-Identifier: Apache-2.0
// The queues between the real-time cycle and the worker: SpscQueue keeps order, refuses when
// full and never loses or duplicates an element across threads; TripleBuffer always hands the
// reader a whole value the writer published, the newest one once it has been published.
#include "joule/daemon/spsc_queue.hpp"

#include <gtest/gtest.h>

#include <thread>

namespace joule::daemon {
namespace {

TEST(SpscQueue, keeps_order_refuses_when_full_and_wraps_around) {
  SpscQueue<int, 4> q;
  int out = 0;
  EXPECT_TRUE(q.empty());
  EXPECT_FALSE(q.pop(out));
  for (int round = 0; round < 10; ++round) {  // the indices wrap many times
    for (int i = 0; i < 4; ++i) EXPECT_TRUE(q.push(round * 10 + i));
    EXPECT_FALSE(q.push(99)) << "a full queue refuses, it does not overwrite";
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(q.pop(out));
      EXPECT_EQ(out, round * 10 + i);
    }
    EXPECT_TRUE(q.empty());
  }
}

TEST(SpscQueue, across_two_threads_every_element_arrives_once_and_in_order) {
  SpscQueue<std::uint64_t, 64> q;
  constexpr std::uint64_t kCount = 200000;
  std::uint64_t refused = 0;
  std::thread producer([&] {
    for (std::uint64_t i = 1; i <= kCount; ++i) {
      while (!q.push(i)) {
        ++refused;
        std::this_thread::yield();
      }
    }
  });
  std::uint64_t expected = 1, value = 0;
  while (expected <= kCount) {
    if (q.pop(value)) {
      ASSERT_EQ(value, expected);
      ++expected;
    } else {
      std::this_thread::yield();
    }
  }
  producer.join();
  EXPECT_TRUE(q.empty());
  std::printf("%llu pushes found the queue full and were retried\n", static_cast<unsigned long long>(refused));
}

struct Pair {
  std::uint64_t a = 0, b = 0;  // always written equal: a torn read shows them different
};

TEST(TripleBuffer, the_reader_gets_the_newest_published_value_and_never_a_torn_one) {
  TripleBuffer<Pair> t;
  EXPECT_EQ(t.read().a, 0U);
  t.back() = {5, 5};
  EXPECT_EQ(t.read().a, 0U) << "nothing published yet";
  t.publish();
  EXPECT_EQ(t.read().a, 5U);
  EXPECT_EQ(t.read().a, 5U) << "the same value again when nothing new came";
  t.back() = {6, 6};
  t.publish();
  t.back() = {7, 7};
  t.publish();
  EXPECT_EQ(t.read().a, 7U) << "the newest, not the oldest unread";

  TripleBuffer<Pair> shared;
  constexpr std::uint64_t kCount = 200000;
  std::thread writer([&] {
    for (std::uint64_t i = 1; i <= kCount; ++i) {
      shared.back() = {i, i};
      shared.publish();
    }
  });
  std::uint64_t last = 0;
  while (last < kCount) {
    const Pair p = shared.read();
    ASSERT_EQ(p.a, p.b) << "a torn value";
    ASSERT_GE(p.a, last) << "older than one already read";
    last = p.a;
  }
  writer.join();
}

}  // namespace
}  // namespace joule::daemon
