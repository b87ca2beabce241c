// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/tx_retry.hpp"

#include <algorithm>

namespace joule::canopen {

std::chrono::microseconds worst_case_backoff(const TxRetryPolicy& policy) noexcept {
  std::chrono::microseconds total{0};
  auto backoff = policy.initial_backoff;
  for (std::uint32_t i = 0; i < policy.max_retries; ++i) {
    total += backoff;
    backoff = std::min(backoff * 2, policy.max_backoff);
  }
  return total;
}

void sleep_for_backoff(std::chrono::microseconds duration) noexcept {
  timespec remaining{};
  remaining.tv_sec = static_cast<time_t>(duration.count() / 1'000'000);
  remaining.tv_nsec = static_cast<long>((duration.count() % 1'000'000) * 1000);
  while (clock_nanosleep(CLOCK_MONOTONIC, 0, &remaining, &remaining) == EINTR) {}
}

}  // namespace joule::canopen
