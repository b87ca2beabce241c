// SPDX-License-Identifier: Apache-2.0
// Repeated log lines: a burst per window per kind, then silence, and the next line that gets
// through says how many were held back. Time is injected.
#include "joule/daemon/logs.hpp"

#include <gtest/gtest.h>

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

TEST(LogLimiter, a_flood_becomes_a_burst_then_a_count) {
  LogLimiter limiter(5, 10s);
  LogLimiter::Clock::time_point t{};
  std::uint64_t suppressed = 0;
  int logged = 0;
  for (int i = 0; i < 1000; ++i) logged += limiter.allow("emcy lift", t + std::chrono::milliseconds{i}, suppressed);
  EXPECT_EQ(logged, 5);
  EXPECT_TRUE(limiter.allow("fault lift", t, suppressed));  // another kind has its own budget
  EXPECT_EQ(suppressed, 0U);
  ASSERT_TRUE(limiter.allow("emcy lift", t + 11s, suppressed));  // the next window
  EXPECT_EQ(suppressed, 995U);
  ASSERT_TRUE(limiter.allow("emcy lift", t + 11s, suppressed));
  EXPECT_EQ(suppressed, 0U);
}

}  // namespace
}  // namespace joule::daemon
