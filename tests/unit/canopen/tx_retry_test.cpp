// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/tx_retry.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace joule::canopen {
namespace {

using namespace std::chrono_literals;

struct FakeWriter {
  std::vector<int> results;  // errno per attempt; the last one repeats
  std::size_t calls = 0;
  int operator()() noexcept {
    const int r = results[std::min(calls, results.size() - 1)];
    ++calls;
    return r;
  }
};

struct RecordingPause {
  std::vector<std::chrono::microseconds>* pauses;
  void operator()(std::chrono::microseconds d) const noexcept { pauses->push_back(d); }
};

TEST(TxRetry, full_queue_is_retried_then_succeeds_and_retries_are_counted) {
  FakeWriter w{{ENOBUFS, ENOBUFS, EAGAIN, 0}};
  std::vector<std::chrono::microseconds> pauses;
  BusStats stats;
  EXPECT_FALSE(send_with_retry(w, RecordingPause{&pauses}, TxRetryPolicy{}, stats));
  EXPECT_EQ(w.calls, 4U);
  EXPECT_EQ(stats.tx_retries, 3U);
  EXPECT_EQ(stats.tx_frames, 1U);
  EXPECT_EQ(stats.tx_failed, 0U);
  EXPECT_EQ(pauses, (std::vector<std::chrono::microseconds>{50us, 100us, 200us}));
}

TEST(TxRetry, a_queue_that_stays_full_fails_after_the_budget_and_is_never_silent) {
  FakeWriter w{{ENOBUFS}};
  std::vector<std::chrono::microseconds> pauses;
  BusStats stats;
  const TxRetryPolicy policy{5, 100us, 300us};
  EXPECT_EQ(send_with_retry(w, RecordingPause{&pauses}, policy, stats), std::errc::no_buffer_space);
  EXPECT_EQ(w.calls, 6U);
  EXPECT_EQ(stats.tx_failed, 1U);
  EXPECT_EQ(stats.tx_frames, 0U);
  EXPECT_EQ(pauses, (std::vector<std::chrono::microseconds>{100us, 200us, 300us, 300us, 300us}));
  EXPECT_EQ(worst_case_backoff(policy), 1200us);
}

TEST(TxRetry, other_errors_are_returned_at_once) {
  FakeWriter w{{ENETDOWN}};
  std::vector<std::chrono::microseconds> pauses;
  BusStats stats;
  EXPECT_EQ(send_with_retry(w, RecordingPause{&pauses}, TxRetryPolicy{}, stats), std::errc::network_down);
  EXPECT_EQ(w.calls, 1U);
  EXPECT_TRUE(pauses.empty());
  EXPECT_EQ(stats.tx_failed, 1U);
}

TEST(TxRetry, retrying_can_be_turned_off) {
  FakeWriter w{{ENOBUFS, 0}};
  std::vector<std::chrono::microseconds> pauses;
  BusStats stats;
  EXPECT_EQ(send_with_retry(w, RecordingPause{&pauses}, TxRetryPolicy{0, 50us, 50us}, stats),
            std::errc::no_buffer_space);
  EXPECT_EQ(w.calls, 1U);
}

}  // namespace
}  // namespace joule::canopen
