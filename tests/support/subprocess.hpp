// SPDX-License-Identifier: Apache-2.0
#pragma once
// Child processes for tests that run can-utils beside the project: spawn with stdout captured,
// read lines with a timeout, and never leave a child behind.

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace joule::testing {

class Subprocess {
 public:
  // Starts argv[0] (searched in PATH) with stdout and stderr into a pipe. Throws on failure.
  explicit Subprocess(const std::vector<std::string>& argv);
  ~Subprocess();
  Subprocess(const Subprocess&) = delete;
  Subprocess& operator=(const Subprocess&) = delete;

  // The next line of output without its newline (the last one may lack it), or nothing if none
  // came within `timeout` or the child closed its output.
  std::optional<std::string> read_line(std::chrono::milliseconds timeout);
  // Waits for the exit status (kills the child after `timeout`); -1 if it was killed.
  int wait(std::chrono::milliseconds timeout);
  // Whether the child has ended (its status is then what wait() returns), without waiting.
  bool exited();
  // Sends a signal (SIGTERM, SIGUSR1, ...).
  void signal(int sig);

 private:
  pid_t pid_ = -1;
  int out_fd_ = -1;
  std::string buffer_;
  bool exited_ = false;
  int status_ = -1;
};

// Runs a command to completion and returns its exit status (-1 if it had to be killed).
int run(const std::vector<std::string>& argv, std::chrono::milliseconds timeout = std::chrono::seconds{10});

}  // namespace joule::testing
