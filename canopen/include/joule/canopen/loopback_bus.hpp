// SPDX-License-Identifier: Apache-2.0
#pragma once
// An in-process CAN bus for unit tests and jouled's simulated bus: every frame sent on one
// endpoint is delivered, in send order, to every other endpoint whose filters pass it, stamped by
// an injected clock. Thread-safe, but a test that drives all endpoints from one thread is fully
// deterministic. Sending allocates nothing and its locks inherit priority; like a socket, an
// endpoint holds a bounded queue (kQueueFrames) and drops what does not fit (rx_dropped).

#include <array>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/pi_mutex.hpp"

namespace joule::canopen {

class LoopbackBus;

class LoopbackNetwork {
 public:
  using Clock = std::function<Timestamp()>;

  // Without a clock every frame is stamped with the epoch.
  explicit LoopbackNetwork(Clock clock = {});
  ~LoopbackNetwork();
  LoopbackNetwork(const LoopbackNetwork&) = delete;
  LoopbackNetwork& operator=(const LoopbackNetwork&) = delete;

  // A new endpoint attached to this network. The network must outlive it.
  std::unique_ptr<LoopbackBus> connect(std::string name = "loop");

  // Delivers a frame to every endpoint, as if another node (or the controller, for an error
  // frame) had put it on the bus.
  void inject(const Frame& frame);

 private:
  friend class LoopbackBus;
  void deliver(const LoopbackBus* sender, const Frame& frame) noexcept;
  void detach(LoopbackBus* endpoint);

  Clock clock_;
  PiMutex mutex_;
  std::vector<LoopbackBus*> endpoints_;
};

class LoopbackBus final : public Bus {
 public:
  ~LoopbackBus() override;

  std::error_code send(const Frame& frame) noexcept override;
  bool receive(ReceivedFrame& out, std::error_code& ec) noexcept override;
  bool wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept override;
  std::error_code set_filters(std::span<const Filter> filters) noexcept override;
  std::error_code set_error_frames(bool enabled) noexcept override;
  const BusStats& stats() const noexcept override { return stats_; }
  std::string_view name() const noexcept override { return name_; }
  int native_handle() const noexcept override { return event_fd_; }

  // Frames waiting to be received.
  std::size_t pending() const;

 private:
  friend class LoopbackNetwork;
  LoopbackBus(LoopbackNetwork& network, std::string name);
  void enqueue(const ReceivedFrame& frame) noexcept;  // called with the network's mutex held

 public:
  static constexpr std::size_t kQueueFrames = 8192;

 private:
  LoopbackNetwork& network_;
  std::string name_;
  int event_fd_ = -1;
  mutable PiMutex mutex_;
  std::unique_ptr<std::array<ReceivedFrame, kQueueFrames>> queue_;
  std::size_t head_ = 0, size_ = 0;
  std::uint64_t dropped_ = 0;
  std::vector<Filter> filters_{Filter::all()};
  bool error_frames_ = true;
  BusStats stats_{};
};

}  // namespace joule::canopen
