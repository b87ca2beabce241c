// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/jouled_log.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>

namespace joule::daemon {

void JouledLog::log(Priority priority, const std::string& message, std::size_t axis) {
  log(priority, message, axis == kNoAxis ? LogFields{} : axis_fields(axis));
}

void JouledLog::log(Priority priority, const std::string& message, const LogFields& fields) {
  if (journal_ && Journal::send(priority, message, fields)) return;
  // Under systemd the <N> prefix sets the journal priority (sd-daemon(3)); elsewhere, a word.
  if (std::getenv("JOURNAL_STREAM") != nullptr) {
    std::fprintf(stderr, "<%d>%s\n", static_cast<int>(priority), message.c_str());
  } else {
    const char* word = priority <= Priority::kError ? "error: " : priority == Priority::kWarning ? "warning: " : "";
    std::fprintf(stderr, "jouled: %s%s\n", word, message.c_str());
  }
  std::fflush(stderr);
}

void JouledLog::limited(Priority priority, const std::string& key, const std::string& message,
                        const LogFields& fields) {
  std::uint64_t suppressed = 0;
  if (!limiter_.allow(key, std::chrono::steady_clock::now(), suppressed)) return;
  log(priority, suppressed == 0 ? message : message + " (" + std::to_string(suppressed) + " more like it suppressed)",
      fields);
}

LogFields JouledLog::axis_fields(std::size_t axis, std::string_view message_id) const {
  LogFields f;
  f.message_id = message_id;
  if (axis < config_.axes.size()) {
    f.axis = config_.axes[axis].name;
    f.node = static_cast<int>(config_.axes[axis].node);
  }
  return f;
}

}  // namespace joule::daemon
