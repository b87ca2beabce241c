// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's files in the log directory: moves.jsonl (one JSON object per finished move and axis,
// flushed and fsync'd as the move ends, so a power cut loses no finished move), the optional
// per-cycle trace.csv and the optional candump -L trace bus.log. reopen() is for SIGHUP after a
// log rotation. Worker thread only.

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <map>
#include <string>
#include <system_error>

#include "joule/canopen/bus.hpp"
#include "joule/daemon/cycle.hpp"
#include "joule/profiles/identify.hpp"

namespace joule::daemon {

class LogFile {
 public:
  LogFile() = default;
  LogFile(std::string path, std::string header = {});
  ~LogFile();
  LogFile(const LogFile&) = delete;
  LogFile& operator=(const LogFile&) = delete;
  LogFile(LogFile&& other) noexcept;
  LogFile& operator=(LogFile&& other) noexcept;

  // Throws std::runtime_error naming the file when it cannot be opened.
  void open();
  void reopen() {
    close();
    open();
  }
  void close();
  // One line (the newline is added), appended whole. A line the file cannot take (a full disk)
  // is kept and written before the next one: nothing is lost while memory holds (10 000 lines;
  // beyond that the oldest are dropped and counted). Returns the error of this attempt.
  std::error_code write(const std::string& line);
  std::error_code sync();  // the held lines, then fsync
  const std::string& path() const noexcept { return path_; }
  bool is_open() const noexcept { return fd_ >= 0; }
  std::size_t held() const noexcept { return held_.size(); }
  std::uint64_t dropped() const noexcept { return dropped_; }

 private:
  std::error_code flush_held();
  std::string path_;
  std::string header_;  // written when the file is new or empty
  int fd_ = -1;
  std::deque<std::string> held_;
  std::uint64_t dropped_ = 0;
};

// Repeated log lines of one kind (an EMCY flood, feedback garbage): at most `burst` lines per
// `window`, then silence, and the next line that gets through says how many were suppressed.
class LogLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  explicit LogLimiter(unsigned burst = 5, std::chrono::seconds window = std::chrono::seconds{10}) noexcept
      : burst_(burst), window_(window) {}
  // True when this line may be logged now; `suppressed` is then the count held back before it.
  bool allow(const std::string& key, Clock::time_point now, std::uint64_t& suppressed);

 private:
  struct Kind {
    Clock::time_point since{};
    unsigned lines = 0;
    std::uint64_t suppressed = 0;
  };
  unsigned burst_;
  std::chrono::seconds window_;
  std::map<std::string, Kind> kinds_;
};

// Creates the directory (and its parents) when missing; throws naming it when it cannot.
void make_directories(const std::string& path);

std::string trace_csv_header();
std::string trace_csv_row(const TraceSample& s, const std::string& axis);

// identify's files in the log directory: the raw samples (identify-AXIS.csv, for a fit of one's
// own) and the measured against the fitted torque (identify-AXIS.svg). Each returns the path it
// wrote, empty when it could not write it.
std::string write_identify_samples(const std::string& directory, const std::string& axis,
                                   const std::vector<profiles::IdentifySample>& samples);
std::string write_identify_plot(const std::string& directory, const std::string& axis, const profiles::MotorFit& fit,
                                const std::string& title);

}  // namespace joule::daemon
