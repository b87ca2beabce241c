// SPDX-License-Identifier: Apache-2.0
#pragma once
// A classic CAN 2.0 frame: 11- or 29-bit identifier, data or remote, DLC 0-8, or an error frame
// as SocketCAN reports it. A Frame is always valid: the factories check their input.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <system_error>

namespace joule::canopen {

enum class IdFormat : std::uint8_t { kStandard, kExtended };

inline constexpr std::uint32_t kMaxStandardId = 0x7FF;
inline constexpr std::uint32_t kMaxExtendedId = 0x1FFF'FFFF;
inline constexpr std::uint8_t kMaxDlc = 8;

enum class FrameErrc {
  kIdOutOfRange = 1,
  kDlcOutOfRange,
};
const std::error_category& frame_category() noexcept;
std::error_code make_error_code(FrameErrc e) noexcept;

enum class FrameKind : std::uint8_t { kData, kRemote, kError };

class Frame {
 public:
  // An empty standard data frame with identifier 0.
  constexpr Frame() noexcept = default;

  // noexcept factories for the real-time path: on bad input `ec` is set and an empty frame returned.
  static Frame data(std::uint32_t id, std::span<const std::uint8_t> payload, IdFormat format,
                    std::error_code& ec) noexcept;
  static Frame remote(std::uint32_t id, std::uint8_t dlc, IdFormat format, std::error_code& ec) noexcept;
  // `error_class` is the CAN_ERR_* class mask (29 bits); data as in linux/can/error.h.
  static Frame error(std::uint32_t error_class, std::span<const std::uint8_t, 8> payload, std::error_code& ec) noexcept;

  // Throwing factories for setup code and tools; the message names the bad value and its range.
  static Frame data(std::uint32_t id, std::span<const std::uint8_t> payload, IdFormat format = IdFormat::kStandard);
  static Frame remote(std::uint32_t id, std::uint8_t dlc, IdFormat format = IdFormat::kStandard);
  static Frame error(std::uint32_t error_class, std::span<const std::uint8_t, 8> payload);

  constexpr std::uint32_t id() const noexcept { return id_; }
  constexpr IdFormat format() const noexcept { return format_; }
  constexpr bool extended() const noexcept { return format_ == IdFormat::kExtended; }
  constexpr FrameKind kind() const noexcept { return kind_; }
  constexpr bool is_remote() const noexcept { return kind_ == FrameKind::kRemote; }
  constexpr bool is_error() const noexcept { return kind_ == FrameKind::kError; }
  constexpr std::uint8_t dlc() const noexcept { return dlc_; }
  // The payload; empty for remote frames, whatever their DLC.
  std::span<const std::uint8_t> payload() const noexcept {
    return {data_.data(), kind_ == FrameKind::kRemote ? 0U : dlc_};
  }
  constexpr std::uint8_t operator[](std::size_t i) const noexcept { return data_[i]; }

  friend constexpr bool operator==(const Frame&, const Frame&) noexcept = default;

 private:
  std::uint32_t id_ = 0;
  IdFormat format_ = IdFormat::kStandard;
  FrameKind kind_ = FrameKind::kData;
  std::uint8_t dlc_ = 0;
  std::array<std::uint8_t, 8> data_{};
};

// One line for humans and test failures: "123 [4] DE AD BE EF", "12345678 remote [2]".
std::string to_string(const Frame& frame);

}  // namespace joule::canopen

template <>
struct std::is_error_code_enum<joule::canopen::FrameErrc> : std::true_type {};
