// SPDX-License-Identifier: Apache-2.0
#pragma once
// The bus level of one cycle: its frames sent as one batch, the interface's state (down, bus-off,
// up again) judged from those sends and the controller's counters, jouled's own kernel SYNC told
// from another producer's, the SYNCs counted, and the master's heartbeat produced. Like the
// cycle it allocates nothing, never waits and never throws once built.

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>

#include "joule/canopen/bus.hpp"
#include "joule/daemon/cycle_messages.hpp"

namespace joule::daemon {

class BusSupervisor {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;
  // At most this many frames a cycle go out in one batch (more are sent in several).
  static constexpr std::size_t kBatch = kMaxAxes + 4;

  BusSupervisor(canopen::Bus& bus, const CycleSetup& setup) noexcept;

  // Queued for this cycle's batch.
  void send(const canopen::Frame& frame) noexcept;
  // The batch goes out, in order (one sendmmsg on SocketCAN).
  void flush() noexcept;
  // Once a cycle, after its sends: the bus state it changed to, if it did. The interface is down
  // when sends fail with ENETDOWN and none went out; the controller bus-off when an error frame
  // said so; up again when frames go out again (down) or come in again (bus-off).
  std::optional<BusState> update() noexcept;
  // A SYNC heard on the cycle's socket: jouled's own kernel SYNC (counted) or another producer's.
  bool own_sync(const canopen::ReceivedFrame& frame) noexcept;
  // A SYNC the cycle sent itself (user space).
  void sent_sync() noexcept { ++syncs_; }
  // The master's heartbeat, queued when it is due.
  void heartbeat(TimePoint now) noexcept;

  BusState state() const noexcept { return state_; }
  std::uint64_t syncs() const noexcept { return syncs_; }  // sent (user space) or heard back (kernel)
  std::uint64_t own_syncs() const noexcept { return own_syncs_; }
  canopen::Timestamp last_own_sync() const noexcept { return last_own_sync_; }
  std::uint64_t send_errors() const noexcept { return send_errors_; }

 private:
  canopen::Bus& bus_;
  std::chrono::nanoseconds period_;
  canopen::NodeId master_node_ = 0;
  std::chrono::milliseconds master_heartbeat_{0};
  std::uint8_t sync_counter_ = 0;
  TimePoint next_heartbeat_{};
  std::array<canopen::Frame, kBatch> tx_{};
  std::size_t tx_count_ = 0;
  std::uint64_t send_errors_ = 0;
  BusState state_ = BusState::kUp;
  bool send_failed_down_ = false;   // a send this cycle found the interface down
  bool sent_ok_ = false;            // a send this cycle went out
  std::uint64_t bus_off_seen_ = 0;  // BusStats::bus_off already acted on
  std::uint64_t rx_seen_ = 0;       // BusStats::rx_frames at the last check
  std::uint64_t syncs_ = 0;
  std::uint64_t own_syncs_ = 0;
  canopen::Timestamp last_own_sync_{};
  std::uint8_t last_counter_ = 0;
  std::array<canopen::Timestamp, 16> recent_syncs_{};  // ring of the last own SYNCs' times
};

}  // namespace joule::daemon
