// SPDX-License-Identifier: Apache-2.0
#pragma once
// The slave's emergency producer (CiA 301, 7.2.7): the EMCY frame on 0x1014's COB-ID with the
// inhibit time of 0x1015, the error register 0x1001 and the pre-defined error field 0x1003
// (newest first, sub-index 0 = count; writing 0 clears it).

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/slave/dictionary.hpp"

namespace joule::canopen::slave {

// Error register 0x1001 bits.
namespace error_register {
inline constexpr std::uint8_t kGeneric = 1U << 0;
inline constexpr std::uint8_t kCurrent = 1U << 1;
inline constexpr std::uint8_t kVoltage = 1U << 2;
inline constexpr std::uint8_t kTemperature = 1U << 3;
inline constexpr std::uint8_t kCommunication = 1U << 4;
inline constexpr std::uint8_t kDeviceProfile = 1U << 5;
inline constexpr std::uint8_t kManufacturer = 1U << 7;
}  // namespace error_register

class EmcyProducer {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;
  static constexpr std::uint8_t kHistory = 8;

  EmcyProducer(Bus& bus, NodeId node, Dictionary& dictionary);

  // Records and sends an error; the generic bit is always set with any other. Within the
  // inhibit time the newest one waits for poll().
  void raise(std::uint16_t code, std::uint8_t register_bits, TimePoint now,
             std::array<std::uint8_t, 5> manufacturer = {});
  // All errors gone: EMCY 0x0000 and an empty error register.
  void clear(TimePoint now);
  void poll(TimePoint now);
  void set_silent(bool silent) noexcept { silent_ = silent; }

 private:
  void send(std::uint16_t code, std::uint8_t reg, const std::array<std::uint8_t, 5>& m, TimePoint now);

  Bus& bus_;
  NodeId node_;
  Dictionary& od_;
  std::optional<TimePoint> last_sent_;
  struct Pending {
    std::uint16_t code;
    std::uint8_t reg;
    std::array<std::uint8_t, 5> manufacturer;
  };
  std::optional<Pending> pending_;
  bool silent_ = false;
};

}  // namespace joule::canopen::slave
