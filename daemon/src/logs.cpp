#include "joule/daemon/logs.hpp"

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
LogFile::LogFile(LogFile&& o) noexcept : path_(std::move(o.path_)), header_(std::move(o.header_)), file_(std::exchange(o.file_, nullptr)) {}
LogFile& LogFile::operator=(LogFile&& o) noexcept {
  if (this != &o) {
    close();
    path_ = std::move(o.path_);
    header_ = std::move(o.header_);
    file_ = std::exchange(o.file_, nullptr);
  }
  return *this;
}

void LogFile::open() {
  if (file_) return;
  file_ = std::fopen(path_.c_str(), "a");
  if (!file_) throw std::runtime_error("cannot open '" + path_ + "' for appending: " + std::strerror(errno));
  if (!header_.empty() && std::ftell(file_) == 0) write(header_);
}

void LogFile::close() {
  if (!file_) return;
  sync();
  std::fclose(file_);
  file_ = nullptr;
}

void LogFile::write(const std::string& line) {
  if (!file_) return;
  std::fwrite(line.data(), 1, line.size(), file_);
  std::fputc('\n', file_);
}

void LogFile::sync() {
  if (!file_) return;
  std::fflush(file_);
  ::fsync(fileno(file_));
}

void make_directories(const std::string& path) {
  if (path.empty()) return;
  for (std::size_t pos = 1; pos <= path.size(); ++pos) {
    if (pos != path.size() && path[pos] != '/') continue;
    const std::string part = path.substr(0, pos);
    if (::mkdir(part.c_str(), 0755) != 0 && errno != EEXIST) {
      throw std::runtime_error("cannot create the directory '" + part + "': " + std::strerror(errno));
    }
  }
  struct stat st{};
  if (::stat(path.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) throw std::runtime_error("'" + path + "' is not a directory");
}

std::string trace_csv_header() {
  return "cycle,axis,reference_rad,setpoint,position_rad,velocity_rad_s,current_a,statusword";
}

std::string trace_csv_row(const TraceSample& s, const std::string& axis) {
  char b[256];
  std::snprintf(b, sizeof b, "%llu,%s,%.9g,%.9g,%.9g,%.9g,%.6g,0x%04X", static_cast<unsigned long long>(s.cycle), axis.c_str(),
                s.reference_rad, s.setpoint, s.position_rad, s.velocity_rad_s, s.current_a, s.statusword);
  return b;
}

}  // namespace joule::daemon
