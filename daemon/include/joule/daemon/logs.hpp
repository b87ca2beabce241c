#pragma once
// jouled's files in the log directory: moves.jsonl (one JSON object per finished move and axis,
// flushed and fsync'd as the move ends, so a power cut loses no finished move), the optional
// per-cycle trace.csv and the optional candump -L trace bus.log. reopen() is for SIGHUP after a
// log rotation. Worker thread only.

#include <cstdio>
#include <string>

#include "joule/canopen/bus.hpp"
#include "joule/daemon/cycle.hpp"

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
  void reopen() { close(); open(); }
  void close();
  void write(const std::string& line);  // one line; the newline is added
  void sync();                          // flush and fsync
  const std::string& path() const noexcept { return path_; }
  bool is_open() const noexcept { return file_ != nullptr; }

 private:
  std::string path_;
  std::string header_;  // written when the file is new or empty
  std::FILE* file_ = nullptr;
};

// Creates the directory (and its parents) when missing; throws naming it when it cannot.
void make_directories(const std::string& path);

std::string trace_csv_header();
std::string trace_csv_row(const TraceSample& s, const std::string& axis);

}  // namespace joule::daemon
