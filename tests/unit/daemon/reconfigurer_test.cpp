// SPDX-License-Identifier: Apache-2.0
// A node that booted again, set up again on its own, against a scripted setup: applied, started
// and enabled; a failure retried with a pause that doubles to 30 s; a boot-up during a setup
// runs it again; a full command queue retries only the enable; its SDO server busy meanwhile.
#include "joule/daemon/reconfigurer.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fake_ports.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using testing::FakeCycle;
using testing::FakeLog;
using Clock = Reconfigurer::Clock;

struct Reconfigure : ::testing::Test {
  config::Config config;
  FakeCycle cycle{2};
  FakeLog log;
  std::vector<std::shared_ptr<Reconfigurer::Job>> jobs;  // started, in order
  std::vector<std::size_t> applied, started;
  Reconfigurer r{config, Reconfigurer::Ports{cycle, log,
                                             [this](std::size_t, std::shared_ptr<Reconfigurer::Job> j) {
                                               jobs.push_back(std::move(j));
                                             },
                                             [this](std::size_t axis, const Configured&) { applied.push_back(axis); },
                                             [this](std::size_t axis) { started.push_back(axis); }}};
  Clock::time_point t{};
  void SetUp() override {
    config.axes.resize(2);
    config.axes[0].name = "lift";
    config.axes[0].node = 2;
    config.axes[1].name = "wheel";
    config.axes[1].node = 3;
  }
  // The latest setup ends (as its thread would).
  void end(const std::string& error = {}) {
    jobs.back()->error = error;
    jobs.back()->done.store(true);
  }
  void pass(std::chrono::milliseconds dt = 10ms) { r.update(t += dt); }
};

TEST_F(Reconfigure, a_booted_node_is_set_up_applied_started_and_enabled) {
  r.booted(1, t);
  ASSERT_EQ(jobs.size(), 1U) << "at once";
  EXPECT_TRUE(r.busy(0, 3));
  EXPECT_FALSE(r.busy(0, 2));
  EXPECT_TRUE(r.running());
  pass();
  EXPECT_TRUE(applied.empty());
  end();
  EXPECT_FALSE(r.running());
  pass();
  EXPECT_EQ(applied, std::vector<std::size_t>{1});
  EXPECT_EQ(started, std::vector<std::size_t>{1});
  ASSERT_EQ(cycle.of(Command::Type::kEnable).size(), 1U);
  EXPECT_EQ(cycle.of(Command::Type::kEnable)[0].axes, 0b10U);
  EXPECT_FALSE(r.pending(1));
  EXPECT_FALSE(r.busy(0, 3));
}

TEST_F(Reconfigure, a_failure_is_retried_after_a_pause_that_doubles_to_thirty_seconds) {
  r.booted(0, t);
  std::chrono::milliseconds expected = 500ms;
  for (int attempt = 1; attempt <= 9; ++attempt) {
    ASSERT_EQ(jobs.size(), static_cast<std::size_t>(attempt));
    end("another master answers");
    pass(1ms);
    EXPECT_TRUE(log.has(Priority::kError, "reconfiguration failed (attempt " + std::to_string(attempt) +
                                              "): another master answers; next in " + std::to_string(expected.count()) +
                                              " ms"));
    pass(expected - 2ms);
    EXPECT_EQ(jobs.size(), static_cast<std::size_t>(attempt)) << "not before the pause";
    pass(2ms);
    expected = std::min(2 * expected, std::chrono::milliseconds{30000});
  }
  end();
  pass();
  EXPECT_TRUE(log.has(Priority::kNotice, "configured again after 10 attempts"));
  EXPECT_EQ(cycle.of(Command::Type::kEnable).size(), 1U);
}

TEST_F(Reconfigure, a_boot_up_during_a_setup_runs_it_once_more_and_its_result_is_not_used) {
  r.booted(0, t);
  r.booted(0, t);  // booted again while the first setup runs
  EXPECT_EQ(jobs.size(), 1U);
  end();
  pass();
  EXPECT_TRUE(applied.empty()) << "what the first setup did is lost with the reboot";
  pass();
  ASSERT_EQ(jobs.size(), 2U);
  end();
  pass();
  EXPECT_EQ(applied.size(), 1U);
}

TEST_F(Reconfigure, a_full_command_queue_retries_only_the_enable) {
  r.booted(0, t);
  end();
  cycle.full = true;
  pass();
  EXPECT_EQ(applied.size(), 1U);
  EXPECT_TRUE(log.has(Priority::kWarning, "configured, but the cycle's command queue is full"));
  pass();
  pass();
  EXPECT_EQ(jobs.size(), 1U) << "not set up again";
  EXPECT_EQ(applied.size(), 1U);
  cycle.full = false;
  pass();
  EXPECT_EQ(cycle.of(Command::Type::kEnable).size(), 1U);
  EXPECT_FALSE(r.pending(0));
  // Booted again while only its enable was missing: set up again, from the start.
  r.booted(0, t);
  EXPECT_EQ(jobs.size(), 2U);
}

}  // namespace
}  // namespace joule::daemon
