// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/journal.hpp"

#include <sys/stat.h>
#include <sys/uio.h>
#include <systemd/sd-journal.h>

#include <array>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace joule::daemon {

bool Journal::stderr_is_journal() noexcept {
  const char* stream = std::getenv("JOURNAL_STREAM");
  if (stream == nullptr) return false;
  struct stat st {};
  if (::fstat(2, &st) != 0) return false;
  std::uintmax_t device = 0, inode = 0;
  if (std::sscanf(stream, "%" SCNuMAX ":%" SCNuMAX, &device, &inode) != 2) return false;
  return device == static_cast<std::uintmax_t>(st.st_dev) && inode == static_cast<std::uintmax_t>(st.st_ino);
}

bool Journal::send(Priority priority, std::string_view message, const LogFields& f) noexcept {
  try {
    std::array<std::string, 10> fields;
    std::size_t n = 0;
    fields[n++] = "MESSAGE=" + std::string(message);
    fields[n++] = "PRIORITY=" + std::to_string(static_cast<int>(priority));
    fields[n++] = "SYSLOG_IDENTIFIER=jouled";
    if (!f.message_id.empty()) fields[n++] = "MESSAGE_ID=" + std::string(f.message_id);
    if (!f.axis.empty()) fields[n++] = "AXIS=" + f.axis;
    if (f.node >= 0) fields[n++] = "NODE=" + std::to_string(f.node);
    if (f.move != 0) fields[n++] = "MOVE=" + std::to_string(f.move);
    if (!f.result.empty()) fields[n++] = "RESULT=" + f.result;
    if (f.has_energy) {
      char b[40];
      std::snprintf(b, sizeof b, "ENERGY_J=%.9g", f.energy_j);
      fields[n++] = b;
    }
    if (f.emcy >= 0) {
      char b[16];
      std::snprintf(b, sizeof b, "EMCY=0x%04X", static_cast<unsigned>(f.emcy) & 0xFFFFU);
      fields[n++] = b;
    }
    std::array<iovec, 10> iov{};
    for (std::size_t k = 0; k < n; ++k) iov[k] = {fields[k].data(), fields[k].size()};
    return sd_journal_sendv(iov.data(), static_cast<int>(n)) == 0;
  } catch (...) {  // out of memory: the caller writes stderr
    return false;
  }
}

}  // namespace joule::daemon
