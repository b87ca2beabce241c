// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/frame.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

namespace joule::canopen {
namespace {

class FrameCategory final : public std::error_category {
 public:
  const char* name() const noexcept override { return "joule.can.frame"; }
  std::string message(int value) const override {
    switch (static_cast<FrameErrc>(value)) {
      case FrameErrc::kIdOutOfRange: return "CAN identifier out of range";
      case FrameErrc::kDlcOutOfRange: return "CAN DLC out of range (0-8)";
    }
    return "unknown CAN frame error";
  }
};

bool id_in_range(std::uint32_t id, IdFormat format) noexcept {
  return id <= (format == IdFormat::kExtended ? kMaxExtendedId : kMaxStandardId);
}

std::string hex(std::uint32_t value) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "0x%X", value);
  return buffer;
}

[[noreturn]] void throw_id_error(std::uint32_t id, IdFormat format) {
  throw std::invalid_argument("CAN identifier " + hex(id) + " out of range: " +
                              (format == IdFormat::kExtended ? "extended identifiers are 0x0-0x1FFFFFFF"
                                                             : "standard identifiers are 0x0-0x7FF"));
}

[[noreturn]] void throw_dlc_error(std::size_t dlc) {
  throw std::invalid_argument("CAN DLC " + std::to_string(dlc) +
                              " out of range: a classic CAN frame carries 0-8 bytes");
}

}  // namespace

const std::error_category& frame_category() noexcept {
  static const FrameCategory category;
  return category;
}

std::error_code make_error_code(FrameErrc e) noexcept { return {static_cast<int>(e), frame_category()}; }

Frame Frame::data(std::uint32_t id, std::span<const std::uint8_t> payload, IdFormat format,
                  std::error_code& ec) noexcept {
  if (!id_in_range(id, format)) {
    ec = FrameErrc::kIdOutOfRange;
    return {};
  }
  if (payload.size() > kMaxDlc) {
    ec = FrameErrc::kDlcOutOfRange;
    return {};
  }
  ec.clear();
  Frame frame;
  frame.id_ = id;
  frame.format_ = format;
  frame.dlc_ = static_cast<std::uint8_t>(payload.size());
  std::copy(payload.begin(), payload.end(), frame.data_.begin());
  return frame;
}

Frame Frame::remote(std::uint32_t id, std::uint8_t dlc, IdFormat format, std::error_code& ec) noexcept {
  if (!id_in_range(id, format)) {
    ec = FrameErrc::kIdOutOfRange;
    return {};
  }
  if (dlc > kMaxDlc) {
    ec = FrameErrc::kDlcOutOfRange;
    return {};
  }
  ec.clear();
  Frame frame;
  frame.id_ = id;
  frame.format_ = format;
  frame.kind_ = FrameKind::kRemote;
  frame.dlc_ = dlc;
  return frame;
}

Frame Frame::error(std::uint32_t error_class, std::span<const std::uint8_t, 8> payload, std::error_code& ec) noexcept {
  if (error_class > kMaxExtendedId) {
    ec = FrameErrc::kIdOutOfRange;
    return {};
  }
  ec.clear();
  Frame frame;
  frame.id_ = error_class;
  frame.format_ = IdFormat::kExtended;
  frame.kind_ = FrameKind::kError;
  frame.dlc_ = kMaxDlc;
  std::copy(payload.begin(), payload.end(), frame.data_.begin());
  return frame;
}

Frame Frame::data(std::uint32_t id, std::span<const std::uint8_t> payload, IdFormat format) {
  if (!id_in_range(id, format)) throw_id_error(id, format);
  if (payload.size() > kMaxDlc) throw_dlc_error(payload.size());
  std::error_code ec;
  return data(id, payload, format, ec);
}

Frame Frame::remote(std::uint32_t id, std::uint8_t dlc, IdFormat format) {
  if (!id_in_range(id, format)) throw_id_error(id, format);
  if (dlc > kMaxDlc) throw_dlc_error(dlc);
  std::error_code ec;
  return remote(id, dlc, format, ec);
}

Frame Frame::error(std::uint32_t error_class, std::span<const std::uint8_t, 8> payload) {
  if (error_class > kMaxExtendedId) {
    throw std::invalid_argument("CAN error class " + hex(error_class) +
                                " out of range: error classes are 29-bit masks");
  }
  std::error_code ec;
  return error(error_class, payload, ec);
}

std::string to_string(const Frame& frame) {
  char buffer[64];
  int n = std::snprintf(buffer, sizeof buffer, frame.extended() ? "%08X" : "%03X", frame.id());
  std::string out(buffer, static_cast<std::size_t>(n));
  if (frame.is_error()) out += " error";
  if (frame.is_remote()) out += " remote";
  out += " [" + std::to_string(frame.dlc()) + "]";
  for (std::uint8_t byte : frame.payload()) {
    std::snprintf(buffer, sizeof buffer, " %02X", byte);
    out += buffer;
  }
  return out;
}

}  // namespace joule::canopen
