// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/bus_supervisor.hpp"

#include <span>
#include <system_error>

namespace joule::daemon {

BusSupervisor::BusSupervisor(canopen::Bus& bus, const CycleSetup& setup) noexcept
    : bus_(bus),
      period_(setup.period),
      master_node_(setup.master_node),
      master_heartbeat_(setup.master_heartbeat),
      sync_counter_(setup.sync_counter) {}

void BusSupervisor::send(const canopen::Frame& frame) noexcept {
  if (tx_count_ == tx_.size()) flush();
  tx_[tx_count_++] = frame;
}

void BusSupervisor::flush() noexcept {
  if (tx_count_ == 0) return;
  std::error_code ec;
  const std::size_t sent = bus_.send_batch(std::span<const canopen::Frame>(tx_.data(), tx_count_), ec);
  if (sent > 0) sent_ok_ = true;
  send_errors_ += tx_count_ - sent;
  tx_count_ = 0;
  if (ec == std::errc::network_down || ec == std::errc::no_such_device || ec == std::errc::network_unreachable) {
    send_failed_down_ = true;
  }
}

std::optional<BusState> BusSupervisor::update() noexcept {
  const canopen::BusStats& s = bus_.stats();
  BusState next = state_;
  if (send_failed_down_ && !sent_ok_) {
    next = BusState::kDown;
  } else if (s.bus_off != bus_off_seen_) {
    bus_off_seen_ = s.bus_off;
    next = BusState::kBusOff;
  } else if (sent_ok_ && (state_ == BusState::kDown || s.rx_frames != rx_seen_)) {
    next = BusState::kUp;  // frames go out again (down), or come in again (bus-off recovered)
  }
  rx_seen_ = s.rx_frames;
  send_failed_down_ = sent_ok_ = false;
  if (next == state_) return std::nullopt;
  state_ = next;
  return next;
}

// jouled's kernel SYNC comes back from this host (on a real bus, a SYNC from the wire is never
// jouled's), with jouled's length and counter sequence, and no faster than the kernel timer can
// send it: the steering keeps its interval above 3/4 of the period, so 16 of them span at least
// 11 periods; another producer at any rate near ours packs 16 into fewer than 9.
bool BusSupervisor::own_sync(const canopen::ReceivedFrame& frame) noexcept {
  const canopen::Frame& f = frame.frame;
  if (!frame.local) return false;
  const bool counter = sync_counter_ >= 2 && sync_counter_ <= 240;
  if (f.dlc() != (counter ? 1U : 0U)) return false;
  if (counter && own_syncs_ > 0) {
    const std::uint8_t next = last_counter_ >= sync_counter_ ? 1 : static_cast<std::uint8_t>(last_counter_ + 1);
    if (f[0] != next) return false;
  }
  const std::size_t slot = own_syncs_ % recent_syncs_.size();
  if (own_syncs_ >= recent_syncs_.size() && frame.timestamp != canopen::Timestamp{}) {
    const auto span = frame.timestamp - recent_syncs_[slot];  // over the last 16 intervals
    if (span < 9 * period_) return false;
  }
  recent_syncs_[slot] = frame.timestamp;
  if (counter) last_counter_ = f[0];
  ++own_syncs_;
  ++syncs_;
  last_own_sync_ = frame.timestamp;
  return true;
}

// While it comes, the drives (0x1016) know their master is alive.
void BusSupervisor::heartbeat(TimePoint now) noexcept {
  if (master_node_ == 0 || master_heartbeat_.count() <= 0 || now < next_heartbeat_) return;
  const std::array<std::uint8_t, 1> operational{0x05};
  std::error_code ec;
  const canopen::Frame hb = canopen::Frame::data(0x700U + master_node_, operational, canopen::IdFormat::kStandard, ec);
  if (!ec) send(hb);
  next_heartbeat_ = now + master_heartbeat_;
}

}  // namespace joule::daemon
