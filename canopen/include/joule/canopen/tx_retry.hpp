// SPDX-License-Identifier: Apache-2.0
#pragma once
// Bounded retry of a send that meets a full transmit queue (ENOBUFS from the qdisc, EAGAIN from a
// full socket buffer). Kept apart from the socket so the policy can be tested with a fake writer.

#include <cerrno>
#include <chrono>
#include <cstdint>
#include <ctime>
#include <system_error>

#include "joule/canopen/bus.hpp"

namespace joule::canopen {

struct TxRetryPolicy {
  // Attempts after the first one; 0 turns retrying off.
  std::uint32_t max_retries = 8;
  // The first pause; each later pause doubles, up to max_backoff.
  std::chrono::microseconds initial_backoff{50};
  std::chrono::microseconds max_backoff{1000};
};

// The worst-case time a send may spend pausing under `policy`.
std::chrono::microseconds worst_case_backoff(const TxRetryPolicy& policy) noexcept;

inline bool is_queue_full(int err) noexcept { return err == ENOBUFS || err == EAGAIN || err == EWOULDBLOCK; }

// Calls `write_once()` (returns 0 or an errno value) until it succeeds, fails with something other
// than a full queue, or the retries are used up. Counts into `stats`; `pause` sleeps.
template <typename WriteOnce, typename Pause>
std::error_code send_with_retry(WriteOnce&& write_once, Pause&& pause, const TxRetryPolicy& policy,
                                BusStats& stats) noexcept {
  auto backoff = policy.initial_backoff;
  for (std::uint32_t attempt = 0;; ++attempt) {
    const int err = write_once();
    if (err == 0) {
      ++stats.tx_frames;
      return {};
    }
    if (!is_queue_full(err)) {
      ++stats.tx_failed;
      return {err, std::system_category()};
    }
    if (attempt >= policy.max_retries) {
      ++stats.tx_failed;
      return std::make_error_code(std::errc::no_buffer_space);
    }
    ++stats.tx_retries;
    pause(backoff);
    backoff = std::min(backoff * 2, policy.max_backoff);
  }
}

// The pause used on real sockets: a relative clock_nanosleep, resumed after signals.
void sleep_for_backoff(std::chrono::microseconds duration) noexcept;

}  // namespace joule::canopen
