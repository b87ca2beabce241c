// SPDX-License-Identifier: Apache-2.0
#pragma once
// The CAN bus as the protocol layers see it. Every call is non-blocking except wait(), never
// throws and never allocates, so the real-time cycle can use it directly.

#include <chrono>
#include <cstdint>
#include <span>
#include <string_view>
#include <system_error>

#include "joule/canopen/frame.hpp"

namespace joule::canopen {

// Receive timestamps are wall-clock time (SO_TIMESTAMPNS), as candump prints them.
using Timestamp = std::chrono::time_point<std::chrono::system_clock, std::chrono::nanoseconds>;

struct ReceivedFrame {
  Frame frame;
  Timestamp timestamp{};
  // Sent by a socket of this host (the kernel's MSG_DONTROUTE), not received from the wire. On
  // vcan every frame is local.
  bool local = false;
};

// A receive filter with the kernel's semantics: a frame passes when
// (frame_id & mask) == (id & mask), or != when `invert`. The flag bits below take part in the
// comparison, so a filter can select the identifier format or remote frames.
struct Filter {
  static constexpr std::uint32_t kExtendedFlag = 0x8000'0000U;  // CAN_EFF_FLAG
  static constexpr std::uint32_t kRemoteFlag = 0x4000'0000U;    // CAN_RTR_FLAG

  std::uint32_t id = 0;
  std::uint32_t mask = 0;
  bool invert = false;

  // Standard frames whose identifier matches `id` under `mask`; extended frames never pass.
  static constexpr Filter standard(std::uint32_t id, std::uint32_t mask = kMaxStandardId) noexcept {
    return {id & kMaxStandardId, (mask & kMaxStandardId) | kExtendedFlag, false};
  }
  static constexpr Filter extended(std::uint32_t id, std::uint32_t mask = kMaxExtendedId) noexcept {
    return {(id & kMaxExtendedId) | kExtendedFlag, (mask & kMaxExtendedId) | kExtendedFlag, false};
  }
  static constexpr Filter all() noexcept { return {}; }
};

// Whether a data or remote frame passes one filter. Error frames are selected separately.
bool matches(const Filter& filter, const Frame& frame) noexcept;
// Whether it passes a filter set: any filter passes it; an empty set passes nothing.
bool matches_any(std::span<const Filter> filters, const Frame& frame) noexcept;

struct BusStats {
  std::uint64_t tx_frames = 0;
  std::uint64_t rx_frames = 0;
  std::uint64_t tx_retries = 0;  // sends repeated after ENOBUFS/EAGAIN (full TX queue)
  std::uint64_t tx_failed = 0;   // sends given up after the retry budget, reported to the caller
  std::uint64_t rx_dropped = 0;  // frames the kernel dropped for a full receive queue
  std::uint64_t error_frames = 0;
  std::uint64_t bus_off = 0;
  std::uint64_t error_passive = 0;
  std::uint64_t error_warning = 0;
  std::uint64_t lost_arbitration = 0;
  std::uint64_t tx_timeouts = 0;
  std::uint64_t controller_problems = 0;
};

class Bus {
 public:
  Bus() = default;
  Bus(const Bus&) = delete;
  Bus& operator=(const Bus&) = delete;
  virtual ~Bus() = default;

  // Queues one frame for transmission. A full queue is retried within a bounded budget; if it
  // stays full, std::errc::no_buffer_space is returned and counted in tx_failed.
  virtual std::error_code send(const Frame& frame) noexcept = 0;

  // Takes one received frame if there is one; returns false when none is waiting or on error
  // (then `ec` is set). Error frames are delivered like any other frame (Frame::is_error()).
  virtual bool receive(ReceivedFrame& out, std::error_code& ec) noexcept = 0;

  // Sends `frames` in order, as one batch where the transport can (SocketCAN: one sendmmsg).
  // Returns how many went out; `ec` says why the rest did not (each counted in tx_failed).
  virtual std::size_t send_batch(std::span<const Frame> frames, std::error_code& ec) noexcept;
  // Takes up to out.size() waiting frames at once (SocketCAN: one recvmmsg); 0 when none is
  // waiting, or on error (`ec`).
  virtual std::size_t receive_batch(std::span<ReceivedFrame> out, std::error_code& ec) noexcept;

  // Blocks until a frame can be received or `timeout` passes; true when one is waiting.
  virtual bool wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept = 0;

  // Replaces the receive filters (empty: receive no data frames). Default: receive everything.
  virtual std::error_code set_filters(std::span<const Filter> filters) noexcept = 0;

  // Error frames are received by default; this turns them off or back on.
  virtual std::error_code set_error_frames(bool enabled) noexcept = 0;

  virtual const BusStats& stats() const noexcept = 0;
  virtual std::string_view name() const noexcept = 0;

  // A file descriptor that polls readable when a frame is waiting, for epoll-driven loops.
  virtual int native_handle() const noexcept = 0;

 protected:
  // Shared bookkeeping for received error frames.
  static void count_error_frame(BusStats& stats, const Frame& frame) noexcept;
};

}  // namespace joule::canopen
