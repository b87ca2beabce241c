// SPDX-License-Identifier: Apache-2.0
#pragma once
// The CANopen master's front door: one bus, the NMT master, an SDO client per configured node,
// the SYNC producer, and the dispatch of every received frame to whoever owns it. Frames nobody
// owns are counted, never fatal. Non-blocking; process() and dispatch() are safe on the cycle.

#include <array>
#include <chrono>
#include <memory>
#include <optional>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/bus_error.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/sdo_client.hpp"

namespace joule::canopen {

class MasterListener : public NmtListener {
 public:
  virtual void OnEmcy(const Emergency&) noexcept {}
  virtual void OnBusError(const BusError&) noexcept {}
  // Any other frame (PDOs above all); the drive layer decodes its own.
  virtual void OnFrame(const ReceivedFrame&) noexcept {}
};

struct MasterStats {
  std::uint64_t frames = 0;
  std::uint64_t sdo_unexpected_node = 0;  // SDO responses from nodes the master has no client for
  std::uint64_t emcy_malformed = 0;
  std::uint64_t receive_errors = 0;
};

class Master {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  explicit Master(Bus& bus, MasterListener* listener = nullptr, std::uint8_t sync_counter_overflow = 0);

  // Setup: a node gets an SDO client with its own timeout and retries, and a heartbeat consumer.
  void add_node(NodeId node, const SdoConfig& sdo = {}, std::chrono::milliseconds heartbeat_timeout = {});
  bool has_node(NodeId node) const noexcept { return valid_node_id(node) && clients_[node] != nullptr; }

  SdoClient* sdo(NodeId node) noexcept { return has_node(node) ? clients_[node].get() : nullptr; }
  NmtMaster& nmt() noexcept { return nmt_; }
  SyncProducer& sync() noexcept { return sync_; }
  Bus& bus() noexcept { return bus_; }

  // Takes every frame waiting on the bus, dispatches it, then polls SDO and heartbeat timeouts.
  void process(TimePoint now) noexcept;
  void dispatch(const ReceivedFrame& frame, TimePoint now) noexcept;
  const MasterStats& stats() const noexcept { return stats_; }

 private:
  Bus& bus_;
  MasterListener* listener_;
  NmtMaster nmt_;
  SyncProducer sync_;
  std::array<std::unique_ptr<SdoClient>, kMaxNodeId + 1> clients_{};
  MasterStats stats_{};
};

}  // namespace joule::canopen
