// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/logs.hpp"

#include <filesystem>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <utility>

namespace joule::daemon {

bool LogLimiter::allow(const std::string& key, Clock::time_point now, std::uint64_t& suppressed) {
  Kind& k = kinds_[key];
  if (k.lines == 0 || now - k.since >= window_) {
    k.since = now;
    k.lines = 0;
  }
  if (k.lines >= burst_) {
    ++k.suppressed;
    return false;
  }
  ++k.lines;
  suppressed = k.suppressed;
  k.suppressed = 0;
  return true;
}

LogFile::LogFile(std::string path, std::string header) : path_(std::move(path)), header_(std::move(header)) {}
LogFile::~LogFile() { close(); }
LogFile::LogFile(LogFile&& o) noexcept
    : path_(std::move(o.path_)),
      header_(std::move(o.header_)),
      fd_(std::exchange(o.fd_, -1)),
      held_(std::move(o.held_)),
      dropped_(o.dropped_) {}
LogFile& LogFile::operator=(LogFile&& o) noexcept {
  if (this != &o) {
    close();
    path_ = std::move(o.path_);
    header_ = std::move(o.header_);
    fd_ = std::exchange(o.fd_, -1);
    held_ = std::move(o.held_);
    dropped_ = o.dropped_;
  }
  return *this;
}

void LogFile::open() {
  if (fd_ >= 0) return;
  fd_ = ::open(path_.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error("cannot open '" + path_ + "' for appending: " + std::strerror(errno));
  struct stat st {};
  if (!header_.empty() && ::fstat(fd_, &st) == 0 && st.st_size == 0) (void)write(header_);
}

void LogFile::close() {
  if (fd_ < 0) return;
  (void)sync();
  ::close(fd_);
  fd_ = -1;
}

std::error_code LogFile::flush_held() {
  // Each line whole, in order; a short or failed write stops here and the rest waits.
  for (int attempts = 0; !held_.empty() && attempts < 100000; ++attempts) {
    const std::string& line = held_.front();
    const ssize_t n = ::write(fd_, line.data(), line.size());
    if (n == static_cast<ssize_t>(line.size())) {
      held_.pop_front();
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    return {n < 0 ? errno : ENOSPC, std::system_category()};
  }
  return {};
}

std::error_code LogFile::write(const std::string& line) {
  if (fd_ < 0) return std::make_error_code(std::errc::bad_file_descriptor);
  constexpr std::size_t kHeldLines = 10000;
  if (held_.size() >= kHeldLines) {
    held_.pop_front();
    ++dropped_;
  }
  held_.push_back(line + "\n");
  return flush_held();
}

std::error_code LogFile::sync() {
  if (fd_ < 0) return {};
  if (std::error_code ec = flush_held()) return ec;
  if (::fsync(fd_) != 0 && errno != EINVAL && errno != EROFS) return {errno, std::system_category()};
  return {};
}

void make_directories(const std::string& path) {
  if (path.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec) throw std::runtime_error("cannot create the directory '" + path + "': " + ec.message());
  if (!std::filesystem::is_directory(path, ec)) throw std::runtime_error("'" + path + "' is not a directory");
}

std::string trace_csv_header() {
  return "cycle,axis,reference_rad,setpoint,position_rad,velocity_rad_s,current_a,statusword";
}

std::string trace_csv_row(const TraceSample& s, const std::string& axis) {
  char b[256];
  std::snprintf(b, sizeof b, "%llu,%s,%.9g,%.9g,%.9g,%.9g,%.6g,0x%04X", static_cast<unsigned long long>(s.cycle),
                axis.c_str(), s.reference_rad, s.setpoint, s.position_rad, s.velocity_rad_s, s.current_a, s.statusword);
  return b;
}

}  // namespace joule::daemon
