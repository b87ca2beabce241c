// SPDX-License-Identifier: Apache-2.0
#pragma once
// CANopen puts every multi-byte value on the bus little-endian (CiA 301, 7.1.4); one reader for
// all the places that take a UNSIGNED32 out of a frame or a byte buffer.

#include <cstdint>
#include <span>

namespace joule::canopen {

// The 4 bytes at the start of `bytes`, which must hold at least 4.
constexpr std::uint32_t load_le32(std::span<const std::uint8_t> bytes) noexcept {
  return std::uint32_t{bytes[0]} | std::uint32_t{bytes[1]} << 8 | std::uint32_t{bytes[2]} << 16 |
         std::uint32_t{bytes[3]} << 24;
}

}  // namespace joule::canopen
