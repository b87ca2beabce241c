// SPDX-License-Identifier: Apache-2.0
// jouled's signals through its signalfd, and the stop they start: SIGHUP reopens, the first
// SIGTERM starts the stop and a second changes nothing, and the stop ends with the cycle's
// shutdown or at its deadline.
#include "joule/daemon/lifecycle.hpp"

#include <gtest/gtest.h>
#include <signal.h>

namespace joule::daemon {
namespace {

TEST(Lifecycle, signals_are_read_from_the_signalfd_and_the_stop_ends_at_shutdown_or_its_deadline) {
  sigset_t before;
  pthread_sigmask(SIG_SETMASK, nullptr, &before);
  {
    Lifecycle life;
    life.take_signals();
    ASSERT_GE(life.signal_fd(), 0);
    EXPECT_FALSE(life.read_signals().hang_up);
    ::raise(SIGHUP);
    Lifecycle::Received r = life.read_signals();
    EXPECT_TRUE(r.hang_up);
    EXPECT_FALSE(r.stop);
    EXPECT_FALSE(life.stopping());
    ::raise(SIGTERM);
    r = life.read_signals();
    EXPECT_TRUE(r.stop);
    EXPECT_TRUE(life.stopping());
    ::raise(SIGINT);
    EXPECT_FALSE(life.read_signals().stop) << "the stop is asked for once";
    const Lifecycle::Clock::time_point t0{std::chrono::seconds{10}};
    life.stop_by(t0 + std::chrono::seconds{2});
    EXPECT_FALSE(life.end_stop_if(false, t0 + std::chrono::seconds{1}));
    EXPECT_FALSE(life.stopped());
    EXPECT_TRUE(life.end_stop_if(false, t0 + std::chrono::seconds{3})) << "the deadline passed";
    Lifecycle other;
    EXPECT_FALSE(other.end_stop_if(true, t0)) << "no stop asked for: nothing ends";
  }
  pthread_sigmask(SIG_SETMASK, &before, nullptr);
}

}  // namespace
}  // namespace joule::daemon
