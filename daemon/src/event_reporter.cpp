// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/event_reporter.hpp"

#include <cstdio>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/drives/enabler.hpp"

namespace joule::daemon {

LogFields EventReporter::axis_fields(std::size_t axis, std::string_view message_id) const {
  LogFields f;
  f.message_id = message_id;
  f.axis = config_.axes[axis].name;
  f.node = static_cast<int>(config_.axes[axis].node);
  return f;
}

bool EventReporter::report(const Event& e) { return report_drive(e) || report_feedback(e) || report_bus(e); }

bool EventReporter::report_drive(const Event& e) {
  if (e.axis >= config_.axes.size()) return false;
  const std::string name = config_.axes[e.axis].name;
  const std::string who = "axis '" + name + "' (node " + std::to_string(config_.axes[e.axis].node) + ")";
  switch (e.type) {
    case Event::Type::kEnabled:
      log_.log(Priority::kInfo, who + ": Operation Enabled", axis_fields(e.axis, message_id::kEnabled));
      broadcast_({{"event", "enabled"}, {"axis", name}});
      return true;
    case Event::Type::kEnableFailed: {
      const std::string why = drives::describe(e.failure, drives::EnablerConfig{}.state_timeout);
      log_.log(Priority::kError, who + ": cannot be enabled: " + why, axis_fields(e.axis, message_id::kEnableFailed));
      broadcast_({{"event", "enable-failed"}, {"axis", name}, {"error", why}});
      return true;
    }
    case Event::Type::kDriveFault: {
      LogFields fields = axis_fields(e.axis, message_id::kDriveFault);
      fields.emcy = e.error_code;
      log_.limited(Priority::kError, "fault " + name,
                   who + ": drive fault, error code " + canopen::hex16(e.error_code) + " " +
                       canopen::error_code_name(e.error_code) + "; the other axes ramp down",
                   fields);
      broadcast_({{"event", "fault"},
                  {"axis", name},
                  {"error_code", canopen::hex16(e.error_code)},
                  {"error", canopen::error_code_name(e.error_code)}});
      return true;
    }
    case Event::Type::kEmcy: {
      LogFields fields = axis_fields(e.axis, message_id::kEmcy);
      fields.emcy = e.error_code;
      log_.limited(e.error_code == 0 ? Priority::kInfo : Priority::kWarning, "emcy " + name,
                   who + ": EMCY " + canopen::hex16(e.error_code) + " " + canopen::error_code_name(e.error_code) +
                       ", error register " + canopen::hex8(e.error_register) +
                       (e.count > 1 ? " (" + std::to_string(e.count) + " in one cycle)" : ""),
                   fields);
      broadcast_({{"event", "emcy"},
                  {"axis", name},
                  {"error_code", canopen::hex16(e.error_code)},
                  {"error", canopen::error_code_name(e.error_code)},
                  {"count", e.count}});
      return true;
    }
    case Event::Type::kHeartbeatLost:
      metrics_.count_heartbeat_lost(e.axis);
      log_.log(Priority::kError,
               who + ": heartbeat lost; the axis refuses moves until it returns, the others ramp down",
               axis_fields(e.axis, message_id::kHeartbeatLost));
      broadcast_({{"event", "heartbeat-lost"}, {"axis", name}});
      return true;
    case Event::Type::kHeartbeatRecovered:
      log_.log(Priority::kInfo, who + ": heartbeat back", axis_fields(e.axis, message_id::kHeartbeatBack));
      broadcast_({{"event", "heartbeat-recovered"}, {"axis", name}});
      return true;
    default: return false;
  }
}

bool EventReporter::report_feedback(const Event& e) {
  if (e.axis >= config_.axes.size()) return false;
  const std::string& name = config_.axes[e.axis].name;
  const std::string who = "axis '" + name + "' (node " + std::to_string(config_.axes[e.axis].node) + ")";
  return report_samples(e, name, who) || report_reaction(e, name, who);
}

// What the drive's samples showed: rejected, garbage, lost, two sources, a jump.
bool EventReporter::report_samples(const Event& e, const std::string& name, const std::string& who) {
  switch (e.type) {
    case Event::Type::kFeedbackRejected: {
      const std::string why(drives::to_string(e.feedback_fault));
      log_.limited(
          Priority::kWarning, "feedback " + name,
          who + ": feedback rejected (" + why + "; " + std::to_string(e.count) + " so far): not used, never sent back",
          axis_fields(e.axis, message_id::kFeedbackRejected));
      broadcast_({{"event", "feedback-rejected"}, {"axis", name}, {"error", why}, {"count", e.count}});
      return true;
    }
    case Event::Type::kGarbageState: {
      const std::string state(drives::to_string(e.state));
      log_.limited(Priority::kWarning, "garbage " + name,
                   who + ": one frame said '" + state +
                       "' and the next samples did not: taken for garbage, not acted on (" + std::to_string(e.count) +
                       " so far)",
                   axis_fields(e.axis, message_id::kFeedbackRejected));
      broadcast_({{"event", "feedback-garbage"}, {"axis", name}, {"state", state}, {"count", e.count}});
      return true;
    }
    case Event::Type::kFeedbackLost: {
      char b[300];
      std::snprintf(b, sizeof b,
                    "%s: feedback lost: no trusted sample for %.0f ms (last at %.6g rad) while jouled drove the "
                    "drive; it quick-stops, and its samples must confirm each other before they are used again",
                    who.c_str(), e.measurement.elapsed_s * 1000.0, e.measurement.final_position_rad);
      log_.log(Priority::kError, b, axis_fields(e.axis, message_id::kFeedbackLost));
      broadcast_({{"event", "feedback-lost"}, {"axis", name}, {"age_ms", e.measurement.elapsed_s * 1000.0}});
      return true;
    }
    case Event::Type::kTwoSources: {
      const auto node = static_cast<unsigned>(config_.axes[e.axis].node);
      log_.log(
          Priority::kCritical,
          "two nodes answer as node " + std::to_string(node) + " (COB-ID " + canopen::cob_id_hex(e.cob_id) + ") on " +
              config_.buses[config_.axes[e.axis].bus].interface + ": " + who +
              " quick-stops and follows neither; a fault reset takes once one of them has been alone for 25 periods. "
              "Give each node its own id",
          axis_fields(e.axis, message_id::kTwoSources));
      broadcast_({{"event", "two-sources"}, {"axis", name}, {"node", node}, {"cob_id", e.cob_id}});
      return true;
    }
    case Event::Type::kPositionJump:
    case Event::Type::kEnabledJump: {
      const bool enabled = e.type == Event::Type::kEnabledJump;
      char b[300];
      std::snprintf(b, sizeof b,
                    enabled ? "%s: the position of the enabled drive jumped from %.6g to %.6g rad: a sample no drive "
                              "can show (garbage or another node on its COB-ID); not used, the drive quick-stops"
                            : "%s: the drive's position changed from %.6g to %.6g rad (a reboot: an encoder that is "
                              "not absolute counts from a new origin); check the position before the next move",
                    who.c_str(), e.measurement.start_position_rad, e.measurement.final_position_rad);
      log_.log(enabled ? Priority::kError : Priority::kWarning, b, axis_fields(e.axis, message_id::kPositionJump));
      broadcast_({{"event", "position-jump"},
                  {"axis", name},
                  {"enabled", enabled},
                  {"from_rad", e.measurement.start_position_rad},
                  {"to_rad", e.measurement.final_position_rad}});
      return true;
    }
    default: return false;
  }
}

// What jouled had the drive do about it: a quick stop and its rest, leaving Operation Enabled.
bool EventReporter::report_reaction(const Event& e, const std::string& name, const std::string& who) {
  switch (e.type) {
    case Event::Type::kQuickStop: {
      const std::string why(to_string(e.reason));
      log_.log(Priority::kWarning, who + ": Quick Stop (" + why + "): the drive brakes on its own ramp (0x6085)",
               axis_fields(e.axis, message_id::kQuickStop));
      broadcast_({{"event", "quick-stop"}, {"axis", name}, {"reason", why}});
      return true;
    }
    case Event::Type::kQuickStopRested:
      log_.log(Priority::kNotice,
               who + ": at rest after its quick stop; Disable Operation. Fault-reset it to move again",
               axis_fields(e.axis, message_id::kQuickStop));
      broadcast_({{"event", "quick-stop-rested"}, {"axis", name}});
      return true;
    case Event::Type::kLeftEnabled: {
      const std::string state(drives::to_string(drives::decode_state(e.statusword)));
      log_.limited(Priority::kWarning, "left " + name,
                   who + ": left Operation Enabled (statusword " + canopen::hex16(e.statusword) + ", " + state + ")",
                   axis_fields(e.axis));
      broadcast_({{"event", "left-enabled"}, {"axis", name}, {"state", state}});
      return true;
    }
    default: return false;
  }
}

bool EventReporter::report_bus(const Event& e) {
  switch (e.type) {
    case Event::Type::kBusChanged: {
      const auto state = e.bus_state;
      const std::string& bus = config_.buses[e.bus].interface;
      if (state == BusState::kUp) {
        log_.log(Priority::kNotice,
                 bus + " is up again; enable or fault-reset the axes that stopped before moving them",
                 with_id(message_id::kBusState));
      } else {
        log_.log(
            Priority::kCritical,
            bus + (state == BusState::kDown ? " is down" : " is bus-off") +
                ": every move ended on it, moves on it are refused until it returns (check the link, the wiring, "
                "termination)" +
                (config_.buses.size() > 1 ? config_.stop_all_on_fault ? "; the other buses' axes ramp down"
                                                                      : "; the other buses move on (stop_all_on_fault "
                                                                        "is false)"
                                          : ""),
            with_id(message_id::kBusState));
      }
      broadcast_({{"event", "bus"},
                  {"bus", config_.buses[e.bus].name},
                  {"interface", bus},
                  {"state", std::string(to_string(state))}});
      return true;
    }
    case Event::Type::kOtherMaster: {
      log_.limited(Priority::kCritical, "other master",
                   "another master on " + config_.buses[e.bus].interface + ": " +
                       (e.cob_id == canopen::cob::kSync ? "a SYNC" : "an NMT command") + " (COB-ID " +
                       canopen::cob_id_hex(e.cob_id) +
                       ") that jouled did not send; every moving axis ramps down. One bus has one master: stop the "
                       "other one",
                   with_id(message_id::kOtherMaster));
      broadcast_({{"event", "other-master"}, {"bus", config_.buses[e.bus].name}, {"cob_id", e.cob_id}});
      return true;
    }
    default: return false;
  }
}

}  // namespace joule::daemon
