#pragma once
// An in-process CAN bus for unit tests: every frame sent on one endpoint is delivered, in send
// order, to every other endpoint whose filters pass it, stamped by an injected clock. Thread-safe,
// but a test that drives all endpoints from one thread is fully deterministic.

#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "joule/canopen/bus.hpp"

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
  void deliver(const LoopbackBus* sender, const Frame& frame);
  void detach(LoopbackBus* endpoint);

  Clock clock_;
  std::mutex mutex_;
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
  void enqueue(const ReceivedFrame& frame);  // called with the network's mutex held

  LoopbackNetwork& network_;
  std::string name_;
  int event_fd_ = -1;
  mutable std::mutex mutex_;
  std::deque<ReceivedFrame> queue_;
  std::vector<Filter> filters_{Filter::all()};
  bool error_frames_ = true;
  BusStats stats_{};
};

}  // namespace joule::canopen
