// SPDX-License-Identifier: Apache-2.0
#pragma once
// SocketCAN raw socket bound to one named interface (can0, vcan0, ...).

#include <string>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/tx_retry.hpp"

namespace joule::canopen {

struct SocketCanOptions {
  TxRetryPolicy tx_retry{};
  // Receive buffer in bytes; 0 keeps the kernel default. As root the limit rmem_max is bypassed.
  int receive_buffer_bytes = 0;
  // Receive our own transmitted frames as well (CAN_RAW_RECV_OWN_MSGS).
  bool receive_own = false;
  bool error_frames = true;
};

class SocketCanBus final : public Bus {
 public:
  // Opens and binds the socket. Throws std::system_error with a message naming the interface
  // and what to do when the interface does not exist, is down, or the kernel has no CAN.
  explicit SocketCanBus(const std::string& interface, const SocketCanOptions& options = {});
  ~SocketCanBus() override;

  std::error_code send(const Frame& frame) noexcept override;
  bool receive(ReceivedFrame& out, std::error_code& ec) noexcept override;
  std::size_t send_batch(std::span<const Frame> frames, std::error_code& ec) noexcept override;
  std::size_t receive_batch(std::span<ReceivedFrame> out, std::error_code& ec) noexcept override;
  bool wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept override;
  std::error_code set_filters(std::span<const Filter> filters) noexcept override;
  std::error_code set_error_frames(bool enabled) noexcept override;
  const BusStats& stats() const noexcept override { return stats_; }
  std::string_view name() const noexcept override { return interface_; }
  int native_handle() const noexcept override { return fd_; }

 private:
  std::string interface_;
  SocketCanOptions options_;
  int fd_ = -1;
  std::uint32_t last_drop_count_ = 0;
  void decode(const void* raw, const void* msg, ReceivedFrame& out) noexcept;
  BusStats stats_{};
};

}  // namespace joule::canopen
