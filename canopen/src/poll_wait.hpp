// SPDX-License-Identifier: Apache-2.0
#pragma once
// Waiting for a descriptor to become readable, shared by the bus implementations.

#include <poll.h>

#include <cerrno>
#include <chrono>
#include <system_error>

namespace joule::canopen::detail {

// ppoll for POLLIN with nanosecond resolution; a signal counts as a timeout. Returns revents.
inline short poll_readable(int fd, std::chrono::nanoseconds timeout, std::error_code& ec) noexcept {
  pollfd pfd{fd, POLLIN, 0};
  if (timeout < std::chrono::nanoseconds::zero()) timeout = std::chrono::nanoseconds::zero();
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(timeout.count() / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(timeout.count() % 1'000'000'000);
  ec.clear();
  const int n = ::ppoll(&pfd, 1, &ts, nullptr);
  if (n < 0) {
    if (errno != EINTR) ec.assign(errno, std::system_category());
    return 0;
  }
  return n > 0 ? pfd.revents : 0;
}

}  // namespace joule::canopen::detail
