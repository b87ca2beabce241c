// SPDX-License-Identifier: Apache-2.0
#pragma once
// NMT slave (CiA 301, 7.3.2): the node's state machine, its boot-up message, the heartbeat
// producer (period from 0x1017) and the node guarding response. Reset node and reset
// communication restore the dictionary's power-on values (all, or 0x1000-0x1FFF), tell the
// application, and boot again, as the standard says.

#include <chrono>
#include <functional>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/slave/dictionary.hpp"

namespace joule::canopen::slave {

struct NmtSlaveStats {
  std::uint64_t commands = 0;
  std::uint64_t bad_frames = 0;  // NMT frames with a DLC other than 2 or an unknown command
  std::uint64_t heartbeats = 0;
};

class NmtSlave {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  NmtSlave(Bus& bus, NodeId node, Dictionary& dictionary) noexcept : bus_(bus), node_(node), od_(dictionary) {}

  // Power-on: the boot-up message, then pre-operational.
  void boot(TimePoint now) noexcept;
  // NMT commands and node guarding requests; true when the frame was one for this node.
  bool on_frame(const Frame& frame, TimePoint now) noexcept;
  // Sends the heartbeat when it is due.
  void poll(TimePoint now) noexcept;

  NmtState state() const noexcept { return state_; }
  // Fault injection: a silent node sends nothing at all (no heartbeat, no boot-up, no guarding).
  void set_heartbeat_enabled(bool enabled) noexcept { heartbeat_enabled_ = enabled; }
  void set_silent(bool silent) noexcept { silent_ = silent; }
  bool silent() const noexcept { return silent_; }

  // Called on reset node / reset communication, after the dictionary was restored and before
  // the boot-up message: the application resets itself here.
  std::function<void(NmtCommand)> on_reset;
  const NmtSlaveStats& stats() const noexcept { return stats_; }

 private:
  void send_state(std::uint8_t value) noexcept;

  Bus& bus_;
  NodeId node_;
  Dictionary& od_;
  NmtState state_ = NmtState::kBootUp;
  TimePoint next_heartbeat_{};
  bool guard_toggle_ = false;
  bool heartbeat_enabled_ = true;
  bool silent_ = false;
  NmtSlaveStats stats_{};
};

}  // namespace joule::canopen::slave
