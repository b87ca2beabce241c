// SPDX-License-Identifier: Apache-2.0
#pragma once
// The one place numbers become hex text: COB-IDs, object addresses, CiA codes and raw bytes, as
// the standards and candump print them (upper-case digits, 0x prefix, fixed width).

#include <cstdint>
#include <span>
#include <string>

namespace joule::canopen {

// "0x" and `digits` upper-case hex digits (more when the value needs them).
std::string hex(std::uint64_t value, int digits);
inline std::string hex8(std::uint8_t value) { return hex(value, 2); }
inline std::string hex16(std::uint16_t value) { return hex(value, 4); }
inline std::string hex32(std::uint32_t value) { return hex(value, 8); }
// An 11-bit COB-ID: 0x181.
inline std::string cob_id_hex(std::uint32_t id) { return hex(id, 3); }
// An object dictionary address: 0x6041:00.
std::string object_address(std::uint16_t index, std::uint8_t sub);
// Bytes as two lower-case digits each, no separator: "0f00".
std::string hex_bytes(std::span<const std::uint8_t> bytes);

}  // namespace joule::canopen
