// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/candump_log.hpp"

#include <array>
#include <charconv>
#include <cstdio>

namespace joule::canopen {
namespace {

constexpr std::uint32_t kErrorFlag = 0x2000'0000U;  // CAN_ERR_FLAG as candump prints it

std::string quoted(std::string_view s) { return "'" + std::string(s) + "'"; }

int hex_digit(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::uint32_t parse_hex_id(std::string_view text) {
  std::uint32_t value = 0;
  for (char c : text) {
    const int d = hex_digit(c);
    if (d < 0) throw std::invalid_argument("identifier " + quoted(text) + " is not hexadecimal");
    value = value * 16U + static_cast<std::uint32_t>(d);
  }
  return value;
}

}  // namespace

LogParseError::LogParseError(std::size_t line, const std::string& what)
    : std::runtime_error("line " + std::to_string(line) + ": " + what), line_(line) {}

Frame parse_frame(std::string_view text) {
  const auto hash = text.find('#');
  if (hash == std::string_view::npos) {
    throw std::invalid_argument("frame " + quoted(text) + " has no '#' (expected <id>#<data>)");
  }
  const std::string_view id_text = text.substr(0, hash);
  std::string_view rest = text.substr(hash + 1);
  if (!rest.empty() && rest.front() == '#') {
    throw std::invalid_argument("frame " + quoted(text) + " is a CAN FD frame; joule speaks classic CAN only");
  }
  if (id_text.size() != 3 && id_text.size() != 8) {
    throw std::invalid_argument("identifier " + quoted(id_text) + " must have 3 (standard) or 8 (extended) hex digits");
  }
  const std::uint32_t raw_id = parse_hex_id(id_text);
  const bool eight = id_text.size() == 8;
  const bool error = eight && (raw_id & kErrorFlag) != 0;
  if (eight && !error && raw_id > kMaxExtendedId) {
    throw std::invalid_argument("identifier " + quoted(id_text) + " out of range 00000000-1FFFFFFF");
  }
  if (!eight && raw_id > kMaxStandardId) {
    throw std::invalid_argument("identifier " + quoted(id_text) + " out of range 000-7FF");
  }
  const IdFormat format = eight ? IdFormat::kExtended : IdFormat::kStandard;

  if (!rest.empty() && (rest.front() == 'R' || rest.front() == 'r')) {
    if (error) throw std::invalid_argument("error frame " + quoted(text) + " cannot be a remote frame");
    rest.remove_prefix(1);
    std::uint8_t dlc = 0;
    if (!rest.empty()) {
      const int d = hex_digit(rest.front());
      if (rest.size() != 1 || d < 0 || d > kMaxDlc) {
        throw std::invalid_argument("remote frame " + quoted(text) + ": DLC after 'R' must be one digit 0-8");
      }
      dlc = static_cast<std::uint8_t>(d);
    }
    return Frame::remote(raw_id, dlc, format);
  }

  std::array<std::uint8_t, 8> bytes{};
  std::size_t count = 0;
  for (std::size_t i = 0; i < rest.size();) {
    if (rest[i] == '.') {
      ++i;
      continue;
    }
    if (i + 1 >= rest.size() || hex_digit(rest[i]) < 0 || hex_digit(rest[i + 1]) < 0) {
      throw std::invalid_argument("data " + quoted(rest) + " must be pairs of hex digits");
    }
    if (count == bytes.size()) {
      throw std::invalid_argument("data " + quoted(rest) + " has more than 8 bytes");
    }
    bytes[count++] = static_cast<std::uint8_t>(hex_digit(rest[i]) * 16 + hex_digit(rest[i + 1]));
    i += 2;
  }
  if (error) return Frame::error(raw_id & ~kErrorFlag, bytes);  // missing bytes read as 0
  return Frame::data(raw_id, std::span<const std::uint8_t>(bytes.data(), count), format);
}

std::string format_frame(const Frame& frame) {
  char buffer[48];
  int n = 0;
  if (frame.is_error()) {
    n = std::snprintf(buffer, sizeof buffer, "%08X#", frame.id() | kErrorFlag);
  } else {
    n = std::snprintf(buffer, sizeof buffer, frame.extended() ? "%08X#" : "%03X#", frame.id());
  }
  std::string out(buffer, static_cast<std::size_t>(n));
  if (frame.is_remote()) {
    out += 'R';
    if (frame.dlc() > 0) out += static_cast<char>('0' + frame.dlc());
    return out;
  }
  for (std::uint8_t byte : frame.payload()) {
    std::snprintf(buffer, sizeof buffer, "%02X", byte);
    out += buffer;
  }
  return out;
}

LogEntry parse_log_line(std::string_view line, std::size_t line_number) {
  auto fail = [&](const std::string& what) -> LogParseError {
    return LogParseError(line_number, what + " in " + quoted(line));
  };
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n' || line.back() == ' ')) {
    line.remove_suffix(1);
  }
  // Fields: "(seconds.fraction)", interface, frame, and an optional direction marker R or T.
  std::array<std::string_view, 4> fields{};
  std::size_t count = 0;
  for (std::size_t pos = 0; pos < line.size();) {
    if (line[pos] == ' ' || line[pos] == '\t') {
      ++pos;
      continue;
    }
    const auto end = line.find_first_of(" \t", pos);
    const auto token = line.substr(pos, end == std::string_view::npos ? line.size() - pos : end - pos);
    if (count == fields.size()) throw fail("unexpected text after the frame");
    fields[count++] = token;
    pos += token.size();
  }
  if (count < 3) throw fail("expected '(seconds.micros) <interface> <id>#<data>'");
  if (count == 4 && fields[3] != "R" && fields[3] != "T") throw fail("unexpected text after the frame");

  const std::string_view stamp = fields[0];
  const auto dot = stamp.find('.');
  if (stamp.size() < 4 || stamp.front() != '(' || stamp.back() != ')' || dot == std::string_view::npos) {
    throw fail("timestamp " + quoted(stamp) + " must look like (1436509052.249713)");
  }
  const std::string_view secs = stamp.substr(1, dot - 1);
  const std::string_view frac = stamp.substr(dot + 1, stamp.size() - dot - 2);
  std::int64_t seconds = 0;
  std::int64_t fraction = 0;
  const auto r1 = std::from_chars(secs.data(), secs.data() + secs.size(), seconds);
  const auto r2 = std::from_chars(frac.data(), frac.data() + frac.size(), fraction);
  if (secs.empty() || frac.empty() || frac.size() > 9 || r1.ec != std::errc{} || r1.ptr != secs.data() + secs.size() ||
      r2.ec != std::errc{} || r2.ptr != frac.data() + frac.size() || seconds < 0 || fraction < 0) {
    throw fail("timestamp " + quoted(stamp) + " must look like (1436509052.249713)");
  }
  for (std::size_t i = frac.size(); i < 9; ++i) fraction *= 10;

  LogEntry entry;
  entry.timestamp = Timestamp{std::chrono::seconds{seconds} + std::chrono::nanoseconds{fraction}};
  entry.interface = std::string(fields[1]);
  try {
    entry.frame = parse_frame(fields[2]);
  } catch (const std::invalid_argument& e) {
    throw LogParseError(line_number, e.what());
  }
  return entry;
}

std::string format_log_line(const LogEntry& entry) {
  const auto ns = entry.timestamp.time_since_epoch().count();
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "(%010lld.%06lld) ", static_cast<long long>(ns / 1'000'000'000),
                static_cast<long long>((ns % 1'000'000'000) / 1000));
  return buffer + entry.interface + " " + format_frame(entry.frame);
}

std::vector<LogEntry> read_log(std::istream& in) {
  std::vector<LogEntry> entries;
  std::string line;
  for (std::size_t number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    entries.push_back(parse_log_line(line, number));
  }
  return entries;
}

void write_log(std::ostream& out, const std::vector<LogEntry>& entries) {
  for (const LogEntry& e : entries) out << format_log_line(e) << '\n';
}

}  // namespace joule::canopen
