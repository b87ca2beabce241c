// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/master.hpp"

#include <array>

namespace joule::canopen {

Master::Master(Bus& bus, MasterListener* listener, std::uint8_t sync_counter_overflow)
    : bus_(bus), listener_(listener), nmt_(bus, listener), sync_(sync_counter_overflow) {}

void Master::add_node(NodeId node, const SdoConfig& sdo, std::chrono::milliseconds heartbeat_timeout) {
  if (!valid_node_id(node)) throw std::invalid_argument("node id " + std::to_string(node) + " is outside 1..127");
  clients_[node] = std::make_unique<SdoClient>(bus_, node, sdo);
  nmt_.watch(node, heartbeat_timeout);
}

void Master::dispatch(const ReceivedFrame& r, TimePoint now) noexcept {
  ++stats_.frames;
  const Frame& f = r.frame;
  if (f.is_error()) {
    if (const auto e = decode_bus_error(f); e && listener_) listener_->OnBusError(*e);
    return;
  }
  if (nmt_.on_frame(f, now)) return;
  if (is_emcy_id(f)) {
    if (const auto e = decode_emcy(f)) {
      if (listener_) listener_->OnEmcy(*e);
    } else {
      ++stats_.emcy_malformed;
    }
    return;
  }
  if (f.kind() == FrameKind::kData && !f.extended() && f.id() > cob::kSdoTxBase &&
      f.id() <= cob::kSdoTxBase + kMaxNodeId) {
    const auto node = static_cast<NodeId>(f.id() - cob::kSdoTxBase);
    if (clients_[node]) {
      clients_[node]->on_frame(f, now);
    } else {
      ++stats_.sdo_unexpected_node;
    }
    return;
  }
  if (listener_) listener_->OnFrame(r);
}

void Master::process(TimePoint now) noexcept {
  // In batches (one recvmmsg on SocketCAN), bounded: a flood cannot hold the cycle here for ever.
  std::array<ReceivedFrame, 32> batch;
  std::error_code ec;
  for (int round = 0; round < 64; ++round) {
    const std::size_t n = bus_.receive_batch(batch, ec);
    for (std::size_t i = 0; i < n; ++i) dispatch(batch[i], now);
    if (n < batch.size()) break;
  }
  if (ec) ++stats_.receive_errors;
  for (auto& c : clients_) {
    if (c) c->poll(now);
  }
  nmt_.poll(now);
}

}  // namespace joule::canopen
