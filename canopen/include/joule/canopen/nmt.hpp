// SPDX-License-Identifier: Apache-2.0
#pragma once
// NMT master (CiA 301, 7.2.8): module control commands, and every node's NMT state tracked from
// its boot-up and heartbeat messages, with a heartbeat consumer timeout per node. Events reach a
// listener through noexcept hooks; nothing here allocates after construction.

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string_view>
#include <system_error>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"

namespace joule::canopen {

std::string_view to_string(NmtState state) noexcept;
std::string_view to_string(NmtCommand command) noexcept;

// The NMT command frame: COB-ID 0, [command, node] with node 0 for all nodes.
Frame nmt_frame(NmtCommand command, NodeId node) noexcept;

// An NMT error control frame (0x700 + node, one byte): a boot-up or a heartbeat, bit 7 (the node
// guarding toggle) masked off. Nothing for any other frame or a state CiA 301 does not define.
struct ErrorControl {
  NodeId node = 0;
  NmtState state = NmtState::kBootUp;
};
std::optional<ErrorControl> parse_error_control(const Frame& frame) noexcept;

class NmtListener {
 public:
  virtual ~NmtListener() = default;
  virtual void OnBoot(NodeId) noexcept {}
  virtual void OnState(NodeId, NmtState) noexcept {}
  virtual void OnHeartbeatLost(NodeId) noexcept {}
  virtual void OnHeartbeatRecovered(NodeId) noexcept {}
};

struct NmtStats {
  std::uint64_t heartbeats = 0;
  std::uint64_t boot_ups = 0;
  std::uint64_t unknown_nodes = 0;  // heartbeats from nodes that are not watched
  std::uint64_t bad_frames = 0;     // wrong DLC or a state byte no state has
};

class NmtMaster {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  explicit NmtMaster(Bus& bus, NmtListener* listener = nullptr) noexcept : bus_(bus), listener_(listener) {}

  // Sends a module control command to one node or (node 0) to all.
  std::error_code command(NmtCommand command, NodeId node) noexcept;

  // Watches a node: its heartbeats are expected every `timeout` (the consumer heartbeat time);
  // zero watches the state without timing it. Heartbeats of unwatched nodes are counted only.
  void watch(NodeId node, std::chrono::milliseconds timeout) noexcept;
  void unwatch(NodeId node) noexcept;
  // The node was heard by other means (its boot-up, on another socket): supervise it from now,
  // in pre-operational until its first heartbeat says otherwise.
  void assume_heard(NodeId node, TimePoint now) noexcept;

  // A received frame; true when it was an NMT error control (boot-up or heartbeat) frame.
  bool on_frame(const Frame& frame, TimePoint now) noexcept;
  // Reports heartbeats that are late.
  void poll(TimePoint now) noexcept;

  // The last state a watched node reported; nothing before it was heard.
  std::optional<NmtState> state(NodeId node) const noexcept;
  bool heartbeat_lost(NodeId node) const noexcept;
  std::optional<TimePoint> last_seen(NodeId node) const noexcept;
  const NmtStats& stats() const noexcept { return stats_; }

 private:
  struct Node {
    bool watched = false;
    bool heard = false;
    bool lost = false;
    NmtState state = NmtState::kBootUp;
    std::chrono::milliseconds timeout{0};
    TimePoint last{};
  };
  Bus& bus_;
  NmtListener* listener_;
  std::array<Node, kMaxNodeId + 1> nodes_{};
  NmtStats stats_{};
};

// SYNC producer (CiA 301, 7.2.5): the caller's cycle decides when; this makes the frames. With a
// counter overflow of 2..240 the frame carries a counter 1..overflow, else it is empty.
class SyncProducer {
 public:
  explicit SyncProducer(std::uint8_t counter_overflow = 0) noexcept : overflow_(counter_overflow) {}
  Frame next() noexcept;
  std::error_code produce(Bus& bus) noexcept { return bus.send(next()); }

 private:
  std::uint8_t overflow_;
  std::uint8_t counter_ = 0;
};

}  // namespace joule::canopen
