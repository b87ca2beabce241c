// SPDX-License-Identifier: Apache-2.0
#pragma once
// The cycle's events that are news, not work: enables, faults, EMCYs, heartbeats, rejected or
// lost feedback, two sources, quick stops, position jumps, the bus's state, another master. Each
// becomes a journal entry (with its MESSAGE_ID and fields; floods through the limiter) and an
// event for the watching clients. Worker thread only.

#include <functional>
#include <string_view>

#include <nlohmann/json.hpp>

#include "joule/config/config.hpp"
#include "joule/daemon/metrics.hpp"
#include "joule/daemon/ports.hpp"

namespace joule::daemon {

class EventReporter {
 public:
  using Broadcast = std::function<void(const nlohmann::json& event)>;
  EventReporter(const config::Config& config, Logger& log, Metrics& metrics, Broadcast broadcast)
      : config_(config), log_(log), metrics_(metrics), broadcast_(std::move(broadcast)) {}
  // False: not an event of these (a move's, a homing's, a boot-up: the daemon routes those).
  bool report(const Event& e);

 private:
  bool report_drive(const Event& e);
  bool report_feedback(const Event& e);
  bool report_samples(const Event& e, const std::string& name, const std::string& who);
  bool report_reaction(const Event& e, const std::string& name, const std::string& who);
  bool report_bus(const Event& e);
  LogFields axis_fields(std::size_t axis, std::string_view message_id = {}) const;

  const config::Config& config_;
  Logger& log_;
  Metrics& metrics_;
  Broadcast broadcast_;
};

}  // namespace joule::daemon
