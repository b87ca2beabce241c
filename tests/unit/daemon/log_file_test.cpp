// SPDX-License-Identifier: Apache-2.0
// moves.jsonl and the traces: lines appended whole, a header once, and a file that cannot take
// a line (a full disk: /dev/full) reports it and keeps the line instead of losing it.
#include "joule/daemon/logs.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace joule::daemon {
namespace {

TEST(LogFile, appends_whole_lines_and_writes_the_header_once) {
  const std::string path = ::testing::TempDir() + "log_file_test-" + std::to_string(::getpid()) + ".csv";
  std::filesystem::remove(path);
  {
    LogFile f(path, "a,b");
    f.open();
    EXPECT_FALSE(f.write("1,2"));
    EXPECT_FALSE(f.sync());
  }
  {
    LogFile f(path, "a,b");
    f.open();  // not empty: no second header
    EXPECT_FALSE(f.write("3,4"));
  }
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  EXPECT_EQ(s.str(), "a,b\n1,2\n3,4\n");
}

TEST(LogFile, a_full_disk_is_reported_and_the_lines_are_held_not_lost) {
  ASSERT_TRUE(std::filesystem::exists("/dev/full"));  // Linux's always-full device
  LogFile f("/dev/full");
  f.open();
  const std::error_code ec = f.write("{\"move\":1}");
  EXPECT_EQ(ec, std::errc::no_space_on_device) << ec.message();
  EXPECT_TRUE(f.sync());
  EXPECT_EQ(f.held(), 1U);
  for (int i = 0; i < 10005; ++i) (void)f.write("{\"move\":2}");
  EXPECT_EQ(f.held(), 10000U);  // bounded: the oldest are dropped and counted
  EXPECT_EQ(f.dropped(), 6U);
}

}  // namespace
}  // namespace joule::daemon
