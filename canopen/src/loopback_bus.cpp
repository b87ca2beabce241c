// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/loopback_bus.hpp"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <system_error>

#include "poll_wait.hpp"

namespace joule::canopen {

LoopbackNetwork::LoopbackNetwork(Clock clock) : clock_(std::move(clock)) {}

LoopbackNetwork::~LoopbackNetwork() = default;

std::unique_ptr<LoopbackBus> LoopbackNetwork::connect(std::string name) {
  std::unique_ptr<LoopbackBus> bus(new LoopbackBus(*this, std::move(name)));
  std::lock_guard lock(mutex_);
  endpoints_.push_back(bus.get());
  return bus;
}

void LoopbackNetwork::inject(const Frame& frame) { deliver(nullptr, frame); }

void LoopbackNetwork::deliver(const LoopbackBus* sender, const Frame& frame) noexcept {
  std::lock_guard lock(mutex_);
  const ReceivedFrame received{frame, clock_ ? clock_() : Timestamp{}, sender != nullptr};
  for (LoopbackBus* endpoint : endpoints_) {
    if (endpoint != sender) endpoint->enqueue(received);
  }
}

void LoopbackNetwork::detach(LoopbackBus* endpoint) {
  std::lock_guard lock(mutex_);
  endpoints_.erase(std::remove(endpoints_.begin(), endpoints_.end(), endpoint), endpoints_.end());
}

LoopbackBus::LoopbackBus(LoopbackNetwork& network, std::string name)
    : network_(network), name_(std::move(name)), queue_(std::make_unique<std::array<ReceivedFrame, kQueueFrames>>()) {
  event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (event_fd_ < 0) throw std::system_error(errno, std::system_category(), "eventfd");
}

LoopbackBus::~LoopbackBus() {
  network_.detach(this);
  ::close(event_fd_);
}

std::error_code LoopbackBus::send(const Frame& frame) noexcept {
  network_.deliver(this, frame);
  ++stats_.tx_frames;
  return {};
}

void LoopbackBus::enqueue(const ReceivedFrame& received) noexcept {
  std::lock_guard lock(mutex_);
  if (received.frame.is_error() ? !error_frames_ : !matches_any(filters_, received.frame)) return;
  if (size_ == kQueueFrames) {
    ++dropped_;  // counted into rx_dropped by the receiver, as the kernel reports it
    return;
  }
  (*queue_)[(head_ + size_) % kQueueFrames] = received;
  ++size_;
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(event_fd_, &one, sizeof one);
}

bool LoopbackBus::receive(ReceivedFrame& out, std::error_code& ec) noexcept {
  ec.clear();
  std::lock_guard lock(mutex_);
  stats_.rx_dropped += dropped_;
  dropped_ = 0;
  if (size_ == 0) return false;
  out = (*queue_)[head_];
  head_ = (head_ + 1) % kQueueFrames;
  --size_;
  if (size_ == 0) {
    std::uint64_t count = 0;
    [[maybe_unused]] const ssize_t n = ::read(event_fd_, &count, sizeof count);
  }
  ++stats_.rx_frames;
  if (out.frame.is_error()) count_error_frame(stats_, out.frame);
  return true;
}

bool LoopbackBus::wait(std::chrono::nanoseconds timeout, std::error_code& ec) noexcept {
  ec.clear();
  if (pending() > 0) return true;
  detail::poll_readable(event_fd_, timeout, ec);
  return pending() > 0;
}

std::error_code LoopbackBus::set_filters(std::span<const Filter> filters) noexcept {
  std::lock_guard lock(mutex_);
  try {
    filters_.assign(filters.begin(), filters.end());
  } catch (const std::bad_alloc&) {
    return std::make_error_code(std::errc::not_enough_memory);
  }
  return {};
}

std::error_code LoopbackBus::set_error_frames(bool enabled) noexcept {
  std::lock_guard lock(mutex_);
  error_frames_ = enabled;
  return {};
}

std::size_t LoopbackBus::pending() const {
  std::lock_guard lock(mutex_);
  return size_;
}

}  // namespace joule::canopen
