// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/bus.hpp"

#include "joule/canopen/bus_error.hpp"

namespace joule::canopen {
namespace {

// The identifier with the kernel's format and remote flags, as filters compare it.
std::uint32_t flagged_id(const Frame& frame) noexcept {
  std::uint32_t id = frame.id();
  if (frame.extended()) id |= Filter::kExtendedFlag;
  if (frame.is_remote()) id |= Filter::kRemoteFlag;
  return id;
}

}  // namespace

bool matches(const Filter& filter, const Frame& frame) noexcept {
  if (frame.is_error()) return false;
  const bool equal = (flagged_id(frame) & filter.mask) == (filter.id & filter.mask);
  return equal != filter.invert;
}

bool matches_any(std::span<const Filter> filters, const Frame& frame) noexcept {
  for (const Filter& f : filters) {
    if (matches(f, frame)) return true;
  }
  return false;
}

std::size_t Bus::send_batch(std::span<const Frame> frames, std::error_code& ec) noexcept {
  ec.clear();
  std::size_t sent = 0;
  for (const Frame& f : frames) {
    if (const std::error_code e = send(f)) {
      if (!ec) ec = e;
    } else {
      ++sent;
    }
  }
  return sent;
}

std::size_t Bus::receive_batch(std::span<ReceivedFrame> out, std::error_code& ec) noexcept {
  ec.clear();
  std::size_t n = 0;
  while (n < out.size() && receive(out[n], ec)) ++n;
  return n;
}

void Bus::count_error_frame(BusStats& stats, const Frame& frame) noexcept {
  const auto error = decode_bus_error(frame);
  if (!error) return;
  ++stats.error_frames;
  if (error->bus_off) ++stats.bus_off;
  if (error->rx_passive || error->tx_passive) ++stats.error_passive;
  if (error->rx_warning || error->tx_warning) ++stats.error_warning;
  if (error->lost_arbitration) ++stats.lost_arbitration;
  if (error->tx_timeout) ++stats.tx_timeouts;
  if (error->controller_problem) ++stats.controller_problems;
}

}  // namespace joule::canopen
