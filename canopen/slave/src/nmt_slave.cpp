// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/slave/nmt_slave.hpp"

namespace joule::canopen::slave {

void NmtSlave::send_state(std::uint8_t value) noexcept {
  if (silent_) return;
  const std::array<std::uint8_t, 1> b{value};
  std::error_code ec;
  (void)bus_.send(Frame::data(cob::heartbeat(node_), b, IdFormat::kStandard, ec));
}

void NmtSlave::boot(TimePoint now) noexcept {
  state_ = NmtState::kBootUp;
  send_state(0x00);
  state_ = NmtState::kPreOperational;
  guard_toggle_ = false;
  next_heartbeat_ = now + std::chrono::milliseconds{od_.get_int(od::kProducerHeartbeatTime, 0)};
}

bool NmtSlave::on_frame(const Frame& f, TimePoint now) noexcept {
  if (f.extended() || f.is_error()) return false;
  if (f.id() == cob::heartbeat(node_) && f.is_remote()) {  // node guarding
    const auto value = static_cast<std::uint8_t>(static_cast<std::uint8_t>(state_) | (guard_toggle_ ? 0x80 : 0x00));
    guard_toggle_ = !guard_toggle_;
    send_state(value);
    return true;
  }
  if (f.id() != cob::kNmt || f.kind() != FrameKind::kData) return false;
  if (f.dlc() != 2) {
    ++stats_.bad_frames;
    return true;
  }
  if (f[1] != 0 && f[1] != node_) return true;
  ++stats_.commands;
  switch (f[0]) {
    case static_cast<std::uint8_t>(NmtCommand::kStart): state_ = NmtState::kOperational; break;
    case static_cast<std::uint8_t>(NmtCommand::kStop): state_ = NmtState::kStopped; break;
    case static_cast<std::uint8_t>(NmtCommand::kEnterPreOperational): state_ = NmtState::kPreOperational; break;
    case static_cast<std::uint8_t>(NmtCommand::kResetNode):
      od_.reset();
      if (on_reset) on_reset(NmtCommand::kResetNode);
      boot(now);
      break;
    case static_cast<std::uint8_t>(NmtCommand::kResetCommunication):
      od_.reset(0x1000, 0x1FFF);
      if (on_reset) on_reset(NmtCommand::kResetCommunication);
      boot(now);
      break;
    default:
      --stats_.commands;
      ++stats_.bad_frames;
      break;
  }
  return true;
}

void NmtSlave::poll(TimePoint now) noexcept {
  const auto period = std::chrono::milliseconds{od_.get_int(od::kProducerHeartbeatTime, 0)};
  if (period.count() <= 0 || !heartbeat_enabled_ || now < next_heartbeat_) return;
  send_state(static_cast<std::uint8_t>(state_));
  ++stats_.heartbeats;
  next_heartbeat_ += period;
  if (next_heartbeat_ <= now) next_heartbeat_ = now + period;  // after a pause, no burst
}

}  // namespace joule::canopen::slave
