// SPDX-License-Identifier: Apache-2.0
#pragma once
// The CiA 301 data types (7.4.7.1) and their encoding: little-endian integers and IEEE floats,
// strings and domains as their bytes. Text forms for tools: "u8 u16 u32 u64 i8 i16 i32 i64 f32
// f64 string domain".

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace joule::canopen {

// CiA 301 static data types (7.4.7.1).
enum class DataType : std::uint16_t {
  kBoolean = 0x0001,
  kInteger8 = 0x0002,
  kInteger16 = 0x0003,
  kInteger32 = 0x0004,
  kUnsigned8 = 0x0005,
  kUnsigned16 = 0x0006,
  kUnsigned32 = 0x0007,
  kReal32 = 0x0008,
  kVisibleString = 0x0009,
  kOctetString = 0x000A,
  kUnicodeString = 0x000B,
  kTimeOfDay = 0x000C,
  kTimeDifference = 0x000D,
  kDomain = 0x000F,
  kInteger24 = 0x0010,
  kReal64 = 0x0011,
  kInteger64 = 0x0015,
  kUnsigned24 = 0x0016,
  kUnsigned64 = 0x001B,
};
const char* to_string(DataType type) noexcept;
// Bits of a fixed-size type; nothing for strings and domains.
std::optional<unsigned> bit_size(DataType type) noexcept;
bool is_signed(DataType type) noexcept;

// The tool name of a type ("u16") and back; strings and domains are "string" and "domain".
std::optional<DataType> parse_type_name(std::string_view name) noexcept;
const char* type_name(DataType type) noexcept;

// Encodes a value written as text: integers in decimal or 0x hex (negative for signed types),
// floats as C++ reads them, strings as their bytes. Throws std::invalid_argument naming the value,
// the type and its range. A domain cannot be written as text (send a file's bytes).
std::vector<std::uint8_t> encode_value(DataType type, std::string_view text);
// The value as text: decimal (and 0x hex for unsigned), floats with full precision, strings
// as they are, other bytes as hex. Throws std::invalid_argument when the length does not match.
std::string format_value(DataType type, std::span<const std::uint8_t> bytes);

}  // namespace joule::canopen
