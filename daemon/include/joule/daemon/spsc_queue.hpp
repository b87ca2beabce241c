// SPDX-License-Identifier: Apache-2.0
#pragma once
// A bounded single-producer single-consumer queue: the real-time cycle and the daemon's worker
// thread talk through these. Fixed storage, no locks, no allocation after construction; push
// fails (and the caller counts it) when the queue is full rather than waiting.

#include <array>
#include <atomic>
#include <cstddef>
#include <type_traits>

namespace joule::daemon {

template <typename T, std::size_t Capacity>
class SpscQueue {
  static_assert(Capacity >= 2 && (Capacity & (Capacity - 1)) == 0, "capacity must be a power of two");
  static_assert(std::is_trivially_copyable_v<T>, "elements are copied by value on the real-time path");

 public:
  bool push(const T& value) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_.load(std::memory_order_acquire) == Capacity) return false;
    slots_[head & (Capacity - 1)] = value;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }
  bool pop(T& out) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return false;
    out = slots_[tail & (Capacity - 1)];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }
  // Producer side: how many are queued (at most this many; the consumer may have taken some).
  std::size_t size() const noexcept {
    return head_.load(std::memory_order_relaxed) - tail_.load(std::memory_order_acquire);
  }
  bool empty() const noexcept { return head_.load(std::memory_order_acquire) == tail_.load(std::memory_order_acquire); }
  // Producer side: false means the next push succeeds (only the producer adds).
  bool full() const noexcept {
    return head_.load(std::memory_order_relaxed) - tail_.load(std::memory_order_acquire) == Capacity;
  }

 private:
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  std::array<T, Capacity> slots_{};
};

// The latest value of something one thread writes and another reads (the cycle's status): three
// slots, the writer never waits and the reader always gets a whole, recent value.
template <typename T>
class TripleBuffer {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  // Writer: fill back(), then publish().
  T& back() noexcept { return slots_[back_]; }
  void publish() noexcept {
    const unsigned old = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
    back_ = old & kIndex;
  }
  // Reader: the newest published value (the same one again when nothing new was published).
  const T& read() noexcept {
    if (middle_.load(std::memory_order_acquire) & kFresh) {
      const unsigned old = middle_.exchange(front_, std::memory_order_acq_rel);
      front_ = old & kIndex;
    }
    return slots_[front_];
  }

 private:
  static constexpr unsigned kFresh = 4, kIndex = 3;
  std::array<T, 3> slots_{};
  unsigned back_ = 0;
  std::atomic<unsigned> middle_{1};
  unsigned front_ = 2;
};

}  // namespace joule::daemon
