// SPDX-License-Identifier: Apache-2.0
// What `jouled --check` finds missing on this machine: a log directory that can be made passes, one
// under a file does not; a control group that does not exist; a metrics directory that does not.
#include "joule/daemon/preflight.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

namespace joule::daemon {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
namespace fs = std::filesystem;

struct Preflight : ::testing::Test {
  std::string root = ::testing::TempDir() + "preflight_" + std::to_string(::getpid());
  config::Config config;
  void SetUp() override {
    fs::remove_all(root);
    fs::create_directories(root);
    config.log.directory = root + "/log/jouled";  // not there yet: jouled makes it
    config.control.socket = root + "/run/jouled.sock";
    config.control.group = "root";
  }
  void TearDown() override { fs::remove_all(root); }
};

TEST_F(Preflight, directories_that_can_be_made_and_an_existing_group_pass) {
  EXPECT_TRUE(startup_problems(config).empty());
  config.metrics.textfile = root + "/joule.prom";
  EXPECT_TRUE(startup_problems(config).empty());
}

TEST_F(Preflight, each_missing_piece_is_named) {
  std::ofstream(root + "/file") << "x";
  config.log.directory = root + "/file/log";  // under a file: cannot be made
  config.control.group = "no-such-group-here";
  config.metrics.textfile = root + "/textfile/joule.prom";
  const std::vector<std::string> p = startup_problems(config);
  ASSERT_EQ(p.size(), 3U) << ::testing::PrintToString(p);
  EXPECT_THAT(p[0], HasSubstr("log.directory " + root + "/file/log: " + root + "/file is not a directory"));
  EXPECT_THAT(p[1], HasSubstr("control.group 'no-such-group-here' does not exist"));
  EXPECT_THAT(p[2],
              HasSubstr("metrics.textfile " + root + "/textfile/joule.prom: " + root + "/textfile does not exist"));
}

}  // namespace
}  // namespace joule::daemon
