// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/nmt.hpp"

namespace joule::canopen {

std::string_view to_string(NmtState state) noexcept {
  switch (state) {
    case NmtState::kBootUp: return "boot-up";
    case NmtState::kStopped: return "stopped";
    case NmtState::kOperational: return "operational";
    case NmtState::kPreOperational: return "pre-operational";
  }
  return "unknown";
}

std::string_view to_string(NmtCommand command) noexcept {
  switch (command) {
    case NmtCommand::kStart: return "start";
    case NmtCommand::kStop: return "stop";
    case NmtCommand::kEnterPreOperational: return "enter pre-operational";
    case NmtCommand::kResetNode: return "reset node";
    case NmtCommand::kResetCommunication: return "reset communication";
  }
  return "unknown";
}

Frame nmt_frame(NmtCommand command, NodeId node) noexcept {
  const std::array<std::uint8_t, 2> bytes{static_cast<std::uint8_t>(command), node};
  std::error_code ec;
  return Frame::data(cob::kNmt, bytes, IdFormat::kStandard, ec);
}

std::error_code NmtMaster::command(NmtCommand command, NodeId node) noexcept {
  if (node > kMaxNodeId) return std::make_error_code(std::errc::invalid_argument);
  return bus_.send(nmt_frame(command, node));
}

void NmtMaster::watch(NodeId node, std::chrono::milliseconds timeout) noexcept {
  if (!valid_node_id(node)) return;
  nodes_[node].watched = true;
  nodes_[node].timeout = timeout;
}

void NmtMaster::assume_heard(NodeId node, TimePoint now) noexcept {
  if (!valid_node_id(node) || !nodes_[node].watched || nodes_[node].heard) return;
  nodes_[node].heard = true;
  nodes_[node].state = NmtState::kPreOperational;
  nodes_[node].last = now;
}

void NmtMaster::unwatch(NodeId node) noexcept {
  if (valid_node_id(node)) nodes_[node] = Node{};
}

std::optional<ErrorControl> parse_error_control(const Frame& frame) noexcept {
  if (frame.kind() != FrameKind::kData || frame.extended() || frame.dlc() != 1) return std::nullopt;
  const std::uint32_t id = frame.id();
  if (id <= cob::kHeartbeatBase || id > cob::kHeartbeatBase + kMaxNodeId) return std::nullopt;
  const auto raw = static_cast<std::uint8_t>(frame[0] & 0x7F);  // bit 7: node guarding toggle
  if (raw != 0x00 && raw != 0x04 && raw != 0x05 && raw != 0x7F) return std::nullopt;
  return ErrorControl{static_cast<NodeId>(id - cob::kHeartbeatBase), static_cast<NmtState>(raw)};
}

bool NmtMaster::on_frame(const Frame& frame, TimePoint now) noexcept {
  if (frame.kind() != FrameKind::kData || frame.extended()) return false;
  const std::uint32_t id = frame.id();
  if (id <= cob::kHeartbeatBase || id > cob::kHeartbeatBase + kMaxNodeId) return false;
  const auto n = static_cast<NodeId>(id - cob::kHeartbeatBase);
  if (frame.dlc() != 1) {
    ++stats_.bad_frames;
    return true;
  }
  const auto raw = static_cast<std::uint8_t>(frame[0] & 0x7F);  // bit 7: node guarding toggle
  if (raw != 0x00 && raw != 0x04 && raw != 0x05 && raw != 0x7F) {
    ++stats_.bad_frames;
    return true;
  }
  Node& node = nodes_[n];
  if (!node.watched) {
    ++stats_.unknown_nodes;
    return true;
  }
  const auto state = static_cast<NmtState>(raw);
  const bool changed = !node.heard || node.state != state;
  node.heard = true;
  node.state = state;
  node.last = now;
  if (state == NmtState::kBootUp) {
    ++stats_.boot_ups;
    if (listener_) listener_->OnBoot(n);
  } else {
    ++stats_.heartbeats;
  }
  if (node.lost) {
    node.lost = false;
    if (listener_) listener_->OnHeartbeatRecovered(n);
  }
  if (changed && listener_) listener_->OnState(n, state);
  return true;
}

void NmtMaster::poll(TimePoint now) noexcept {
  for (std::size_t i = 1; i <= kMaxNodeId; ++i) {
    Node& node = nodes_[i];
    if (!node.watched || !node.heard || node.lost || node.timeout.count() == 0) continue;
    if (now - node.last > node.timeout) {
      node.lost = true;
      if (listener_) listener_->OnHeartbeatLost(static_cast<NodeId>(i));
    }
  }
}

std::optional<NmtState> NmtMaster::state(NodeId node) const noexcept {
  if (!valid_node_id(node) || !nodes_[node].heard) return std::nullopt;
  return nodes_[node].state;
}

bool NmtMaster::heartbeat_lost(NodeId node) const noexcept { return valid_node_id(node) && nodes_[node].lost; }

std::optional<NmtMaster::TimePoint> NmtMaster::last_seen(NodeId node) const noexcept {
  if (!valid_node_id(node) || !nodes_[node].heard) return std::nullopt;
  return nodes_[node].last;
}

Frame SyncProducer::next() noexcept {
  std::error_code ec;
  if (overflow_ < 2 || overflow_ > 240) return Frame::data(cob::kSync, {}, IdFormat::kStandard, ec);
  counter_ = counter_ >= overflow_ ? 1 : static_cast<std::uint8_t>(counter_ + 1);
  const std::array<std::uint8_t, 1> c{counter_};
  return Frame::data(cob::kSync, c, IdFormat::kStandard, ec);
}

}  // namespace joule::canopen
