// SPDX-License-Identifier: Apache-2.0
#pragma once
// The can-utils log format, as written by `candump -L` / `candump -l` and read by `canplayer`:
//   (1436509052.249713) vcan0 123#DEADBEEF
// Standard identifiers have 3 hex digits, extended ones 8; "123#R" is a remote frame ("123#R4"
// with a DLC); an 8-digit identifier with bit 29 set (0x20000000) is an error frame.

#include <istream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "joule/canopen/bus.hpp"

namespace joule::canopen {

struct LogEntry {
  Timestamp timestamp{};
  std::string interface;
  Frame frame;
  friend bool operator==(const LogEntry&, const LogEntry&) = default;
};

class LogParseError : public std::runtime_error {
 public:
  LogParseError(std::size_t line, const std::string& what);
  std::size_t line() const noexcept { return line_; }

 private:
  std::size_t line_;
};

// "123#DEADBEEF", the frame part alone (as cansend takes it). Throws std::invalid_argument.
Frame parse_frame(std::string_view text);
std::string format_frame(const Frame& frame);

// One whole log line. Throws LogParseError with `line_number` in its message.
LogEntry parse_log_line(std::string_view line, std::size_t line_number = 1);
std::string format_log_line(const LogEntry& entry);

// Every line of a log; blank lines are skipped. Throws LogParseError at the first bad line.
std::vector<LogEntry> read_log(std::istream& in);
void write_log(std::ostream& out, const std::vector<LogEntry>& entries);

}  // namespace joule::canopen
