// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's messages: journal entries with fields under systemd (journal.hpp), else lines on
// stderr ("jouled: error: ..."); lines of a kind that can repeat fast go through a limiter.
// Worker thread only.

#include <cstdint>
#include <string>
#include <string_view>

#include "joule/config/config.hpp"
#include "joule/daemon/journal.hpp"
#include "joule/daemon/logs.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon {

class JouledLog final : public Logger {
 public:
  explicit JouledLog(const config::Config& config) : config_(config) {}
  // Journal entries from now on, when stderr is the journal.
  void use_journal_if_connected() noexcept { journal_ = Journal::stderr_is_journal(); }

  void log(Priority priority, const std::string& message, std::size_t axis = kNoAxis) override;
  void log(Priority priority, const std::string& message, const LogFields& fields) override;
  // A line of a kind that may repeat fast (EMCY, faults, feedback): at most a burst per window
  // per `key`, the next one saying how many were held back.
  void limited(Priority priority, const std::string& key, const std::string& message,
               const LogFields& fields = {}) override;
  // An axis's fields: its name and node.
  LogFields axis_fields(std::size_t axis, std::string_view message_id = {}) const;

 private:
  const config::Config& config_;
  bool journal_ = false;
  LogLimiter limiter_;
};

}  // namespace joule::daemon
