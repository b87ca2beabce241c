// SPDX-License-Identifier: Apache-2.0
// The systemd notify protocol against a real AF_UNIX datagram socket, as systemd's manager binds
// it: the messages byte for byte, the abstract namespace, and that a manager that does not read
// never blocks the daemon and still gets READY and the newest status once it reads again.
#include "joule/daemon/notify.hpp"
#include "joule/daemon/service_status.hpp"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

namespace joule::daemon {
namespace {

class Manager {
 public:
  explicit Manager(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    socklen_t length = sizeof a;
    if (path[0] == '@') {
      a.sun_path[0] = '\0';
      length = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + path.size());
    } else {
      ::unlink(path.c_str());
    }
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), length), 0);
  }
  ~Manager() { ::close(fd_); }
  std::vector<std::string> received() {
    std::vector<std::string> out;
    char b[4096];
    for (ssize_t n; (n = ::recv(fd_, b, sizeof b, 0)) > 0;) out.emplace_back(b, static_cast<std::size_t>(n));
    return out;
  }

 private:
  int fd_ = -1;
};

std::string socket_path(const char* name) {
  return ::testing::TempDir() + "joule-notify-" + std::to_string(::getpid()) + name;
}

TEST(Notify, sends_ready_status_watchdog_and_stopping_as_sd_notify_does) {
  const std::string path = socket_path("a");
  Manager m(path);
  Notifier n(path);
  ASSERT_TRUE(n.enabled());
  n.ready("1 axes enabled");
  n.status("1 axes enabled");  // unchanged: not sent again
  n.status("moving");
  n.watchdog();
  n.stopping("ramping down");
  EXPECT_EQ(m.received(), (std::vector<std::string>{"READY=1\nSTATUS=1 axes enabled", "STATUS=moving", "WATCHDOG=1",
                                                    "STOPPING=1\nSTATUS=ramping down"}));
}

TEST(Notify, reaches_a_socket_in_the_abstract_namespace) {
  const std::string path = "@joule-notify-" + std::to_string(::getpid());
  Manager m(path);
  Notifier n(path);
  n.ready("ok");
  EXPECT_EQ(m.received(), (std::vector<std::string>{"READY=1\nSTATUS=ok"}));
}

TEST(Notify, a_manager_that_does_not_read_never_blocks_and_gets_the_newest_status_later) {
  const std::string path = socket_path("b");
  Manager m(path);
  Notifier n(path);
  n.ready("up");
  for (int i = 0; i < 5000; ++i) {  // far beyond the socket's queue; none of these may block
    n.watchdog();
    n.status("status " + std::to_string(i));
  }
  EXPECT_LE(n.waiting(), 2U);  // at most one watchdog and the newest status wait
  std::vector<std::string> all = m.received();
  EXPECT_TRUE(n.flush());
  for (auto& s : m.received()) all.push_back(s);
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.front(), "READY=1\nSTATUS=up");
  EXPECT_EQ(all.back(), "STATUS=status 4999");
}

TEST(Notify, does_nothing_without_a_notify_socket) {
  Notifier n(std::string{});
  EXPECT_FALSE(n.enabled());
  n.ready("x");
  EXPECT_TRUE(n.flush());
  EXPECT_FALSE(Notifier("relative/path").enabled());  // sd_notify accepts only absolute or '@' names
}

// The worker's cadence: WATCHDOG=1 at the interval only while the cycle makes progress (a stuck
// real-time thread is left to systemd), a STATUS= line once a second with the axes' counts, and
// none while stopping.
TEST(ServiceStatus, the_watchdog_follows_the_cycle_and_the_status_comes_once_a_second) {
  using namespace std::chrono_literals;
  const std::string path = socket_path("s");
  Manager m(path);
  ServiceStatus service(path, std::chrono::microseconds{500'000});
  Status s{};
  s.axes[0].state = drives::State::kOperationEnabled;
  s.axes[0].phase = Phase::kMoving;
  s.axes[1].lost = true;
  s.stats.worst_latency_ns = 123'000;
  const ServiceStatus::Clock::time_point t0{std::chrono::seconds{100}};
  s.cycle = 1;
  service.update(s, 2, t0, false);
  EXPECT_EQ(m.received(), (std::vector<std::string>{
                              "WATCHDOG=1",
                              "STATUS=1/2 axes enabled, 1 moving, 0 fault, 1 lost, 0 not homed; worst latency 123 us, "
                              "0 overruns"}));
  service.update(s, 2, t0 + 600ms, false);  // the cycle did not move on: no watchdog
  EXPECT_TRUE(m.received().empty());
  s.cycle = 2;
  s.axes[0].phase = Phase::kHolding;
  service.update(s, 2, t0 + 700ms, false);
  EXPECT_EQ(m.received(), std::vector<std::string>{"WATCHDOG=1"});
  service.update(s, 2, t0 + 1100ms, true);  // stopping: the STOPPING line stands
  EXPECT_TRUE(m.received().empty());
  service.update(s, 2, t0 + 1100ms, false);
  EXPECT_EQ(m.received(), (std::vector<std::string>{"STATUS=1/2 axes enabled, 0 moving, 0 fault, 1 lost, 0 not "
                                                    "homed; worst latency 123 us, 0 overruns"}));
}

}  // namespace
}  // namespace joule::daemon
