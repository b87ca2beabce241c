// SPDX-License-Identifier: Apache-2.0
#pragma once
// Emergency messages (CiA 301, 7.2.7): decoding, and the names of the common error codes of
// CiA 301 and CiA 402.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/frame.hpp"

namespace joule::canopen {

struct Emergency {
  NodeId node = 0;
  std::uint16_t error_code = 0;     // 0x0000: error reset or no error
  std::uint8_t error_register = 0;  // 0x1001
  std::array<std::uint8_t, 5> manufacturer{};
};

// An EMCY of a node (COB-ID 0x081..0x0FF, 8 bytes). Nothing for other frames, and for an EMCY
// with a DLC other than 8 (a malformed one; count it).
std::optional<Emergency> decode_emcy(const Frame& frame) noexcept;
bool is_emcy_id(const Frame& frame) noexcept;

// The standard's name of an error code, the most specific one known: the code itself, else its
// sub-class (0xFFF0), class (0xFF00) or group (0xF000). "Following error" for 0x8611.
const char* error_code_name(std::uint16_t code) noexcept;

// "node 2: EMCY 0x8611 Following error, error register 0x21, manufacturer 00 00 00 00 00"
std::string describe(const Emergency& emcy);

}  // namespace joule::canopen
