// SPDX-License-Identifier: Apache-2.0
// The tools' command lines: the nearest command within two edits (a transposition is one), usage
// errors as one line that says what was wrong, and every binary's exit status for --version (0),
// an unknown command, an argument a command does not take and a non-positive duration (2).
#include "joule/cli/cli.hpp"

#include <gmock/gmock.h>
#include <grp.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <string>

namespace joule::cli {
namespace {

using ::testing::HasSubstr;

TEST(Cli, the_nearest_command_is_within_two_edits) {
  const std::vector<std::string> names{"move", "status", "stop", "energy", "enable"};
  EXPECT_EQ(nearest("mvoe", names), "move");
  EXPECT_EQ(nearest("stauts", names), "status");
  EXPECT_EQ(nearest("stp", names), "stop");
  EXPECT_EQ(nearest("enrgy", names), "energy");
  EXPECT_EQ(nearest("frobnicate", names), "");
}

struct Parsed {
  std::string message;
  int status = -1;
};

Parsed parse_line(std::vector<const char*> argv) {
  CLI::App app{"test"};
  app.require_subcommand(1);
  auto* move = app.add_subcommand("move", "");
  std::vector<std::string> targets;
  double duration = 1.0;
  move->add_option("targets", targets)->required();
  move->add_option("--duration", duration)->check(positive("s"));
  app.add_subcommand("status", "");
  app.add_option("--socket", targets);
  argv.insert(argv.begin(), "tool");
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
  } catch (const CLI::ParseError& e) {
    return {usage_message(app, e, static_cast<int>(argv.size()), argv.data()), e.get_exit_code()};
  }
  return {"", 0};
}

TEST(Cli, a_usage_error_says_what_was_wrong) {
  EXPECT_EQ(parse_line({"mvoe", "lift"}).message, "unknown command 'mvoe'; did you mean 'move'?");
  EXPECT_EQ(parse_line({"--socket", "move", "frobnicate"}).message,
            "unknown command 'frobnicate' (the commands: move, status)")
      << "an option's value is not a command";
  EXPECT_THAT(parse_line({"status", "lift"}).message, HasSubstr("lift"));
  EXPECT_EQ(parse_line({"move", "lift", "--duration", "0"}).message, "--duration: 0 is not above 0 s");
  EXPECT_EQ(parse_line({"move", "lift", "--duration", "nan"}).message, "--duration: nan is not above 0 s");
  EXPECT_EQ(parse_line({"move", "lift", "--duration", "2x"}).message, "--duration: '2x' is not a number");
  EXPECT_EQ(parse_line({"move", "lift", "--durtion", "2"}).message,
            "unknown option '--durtion'; did you mean '--duration'?");
  EXPECT_EQ(parse_line({"move", "lift", "--duration", "2"}).message, "");
}

// A tool run with these arguments: its exit status and what it printed (stdout and stderr).
std::pair<int, std::string> run(const std::string& command) {
  std::string out;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (p == nullptr) return {-1, ""};
  std::array<char, 512> buf{};
  while (std::fgets(buf.data(), buf.size(), p) != nullptr) out += buf.data();
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(Cli, every_tool_has_its_version_and_exits_2_on_a_usage_error) {
  const std::vector<std::pair<std::string, std::string>> tools{{"jouled", JOULED_EXE},
                                                               {"joulectl", JOULECTL_EXE},
                                                               {"joule-profile", JOULE_PROFILE_EXE},
                                                               {"joule-vdrive", JOULE_VDRIVE_EXE}};
  for (const auto& [name, exe] : tools) {
    SCOPED_TRACE(name);
    const auto [status, out] = run(exe + " --version");
    EXPECT_EQ(status, 0) << out;
    EXPECT_EQ(out, name + " " + std::string(version()) + "\n");
    const auto [bad, why] = run(exe + " --no-such-option");
    EXPECT_EQ(bad, kUsageError) << why;
    EXPECT_THAT(why, HasSubstr(name + ": ")) << "the tool's name, then what was wrong";
    EXPECT_THAT(why, HasSubstr("--no-such-option"));
  }
  const auto [unknown, why] = run(std::string(JOULECTL_EXE) + " mvoe lift --to 1");
  EXPECT_EQ(unknown, kUsageError);
  EXPECT_EQ(why, "joulectl: unknown command 'mvoe'; did you mean 'move'?; see joulectl --help\n");
  const auto [extra, extra_why] = run(std::string(JOULECTL_EXE) + " status lift");
  EXPECT_EQ(extra, kUsageError) << extra_why;
  const auto [zero, zero_why] = run(std::string(JOULECTL_EXE) + " move lift --to 1 --duration 0");
  EXPECT_EQ(zero, kUsageError) << zero_why;
  EXPECT_THAT(zero_why, HasSubstr("--duration"));
  const auto [profile, profile_why] = run(std::string(JOULE_PROFILE_EXE) + " optimise");
  EXPECT_EQ(profile, kUsageError);
  EXPECT_THAT(profile_why, HasSubstr("did you mean 'optimize'?"));
}

// A user outside the socket's group is told which group to join, not asked whether jouled runs.
TEST(Cli, a_socket_of_another_group_names_the_group_to_join) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run joulectl as another user";
  const std::string dir = ::testing::TempDir() + "cli_socket_" + std::to_string(::getpid());
  ::mkdir(dir.c_str(), 0755);
  const std::string path = dir + "/jouled.sock";
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
  ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(fd, 1), 0);
  ASSERT_EQ(::chmod(path.c_str(), 0660), 0);
  const struct group* g = ::getgrnam("root");
  ASSERT_NE(g, nullptr);
  ASSERT_EQ(::chown(path.c_str(), 0, g->gr_gid), 0);
  const auto [status, out] = run("setpriv --reuid=65534 --regid=65534 --clear-groups " + std::string(JOULECTL_EXE) +
                                 " --socket " + path + " status");
  ::close(fd);
  ::unlink(path.c_str());
  ::rmdir(dir.c_str());
  EXPECT_EQ(status, 1) << out;
  EXPECT_THAT(out, HasSubstr("Permission denied): the socket is for group 'root' (control.group)"));
  EXPECT_THAT(out, HasSubstr("usermod -aG root"));
}

}  // namespace
}  // namespace joule::cli
