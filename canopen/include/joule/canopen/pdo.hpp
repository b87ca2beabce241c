// SPDX-License-Identifier: Apache-2.0
#pragma once
// Process data objects (CiA 301, 7.2.2): a mapping description, the encoding of mapped values
// into a frame and back, and the SDO writes that configure a PDO on a remote node in the
// standard's order.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/sdo_client.hpp"

namespace joule::canopen {

// One mapping entry: the object and its length in bits (the 0xIIIISSLL of 0x1600/0x1A00).
struct MappedObject {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t bits = 0;
  friend bool operator==(const MappedObject&, const MappedObject&) = default;
};
constexpr std::uint32_t mapping_entry(const MappedObject& m) noexcept {
  return std::uint32_t{m.index} << 16 | std::uint32_t{m.sub} << 8 | m.bits;
}
constexpr MappedObject parse_mapping_entry(std::uint32_t e) noexcept {
  return {static_cast<std::uint16_t>(e >> 16), static_cast<std::uint8_t>(e >> 8), static_cast<std::uint8_t>(e)};
}

struct PdoMapping {
  static constexpr std::size_t kMaxObjects = 8;
  std::array<MappedObject, kMaxObjects> objects{};
  std::size_t count = 0;

  // Throws std::invalid_argument when more than 8 objects or 64 bits, or a length is not 8, 16,
  // 24, 32, 40, 48, 56 or 64 bits (joule maps whole bytes).
  static PdoMapping of(std::initializer_list<MappedObject> objects);
  std::span<const MappedObject> entries() const noexcept { return {objects.data(), count}; }
  std::size_t bytes() const noexcept;
};

// Packs raw values (little-endian, each truncated to its length) into the PDO's payload.
std::error_code encode_pdo(const PdoMapping& mapping, std::span<const std::uint64_t> values, std::uint32_t cob_id,
                           Frame& out) noexcept;
// Unpacks a received PDO; std::errc::message_size when the frame is shorter than the mapping.
std::error_code decode_pdo(const PdoMapping& mapping, const Frame& frame, std::span<std::uint64_t> values) noexcept;

enum class PdoDirection { kReceive, kTransmit };  // as the node sees it: RPDO it receives, TPDO it sends

// Transmission types (CiA 301, 7.5.2.36): 0 synchronous acyclic, 1-240 every n-th SYNC,
// 252/253 on RTR, 254/255 event-driven.
inline constexpr std::uint8_t kTransmissionSynchronousAcyclic = 0;
inline constexpr std::uint8_t kTransmissionEventManufacturer = 254;
inline constexpr std::uint8_t kTransmissionEventProfile = 255;
bool valid_transmission_type(std::uint8_t type) noexcept;

struct PdoConfig {
  PdoDirection direction = PdoDirection::kReceive;
  unsigned number = 1;       // 1..512; the predefined COB-IDs exist for 1..4
  std::uint32_t cob_id = 0;  // 0: the predefined one for the node
  std::uint8_t transmission_type = 1;
  std::uint16_t inhibit_time_100us = 0;  // TPDO only
  std::uint16_t event_timer_ms = 0;
  PdoMapping mapping{};
};

struct SdoWrite {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint32_t value;
  std::uint8_t size;  // bytes
  friend bool operator==(const SdoWrite&, const SdoWrite&) = default;
};

// Performs one write as an expedited download (blocking, for setup).
std::error_code perform(Bus& bus, NodeId node, const SdoWrite& write, const SdoConfig& sdo = {});
// "writing 0x1600:01 = 0x60400010: SDO abort ..." for messages about a failed write.
std::string describe_failure(const SdoWrite& write, const std::error_code& ec);

// The writes that configure `config` on node `node`: invalidate the COB-ID (bit 31), the
// transmission parameters, mapping count 0, the entries, the count, then the valid COB-ID.
// Throws std::invalid_argument for a PDO number, transmission type or COB-ID out of range.
std::vector<SdoWrite> pdo_configuration(const PdoConfig& config, NodeId node);

// Runs the writes on the bus (blocking, for setup). Stops at the first failure and says which
// write failed: "RPDO1 of node 2: writing 0x1600:01 = 0x60400010: SDO abort ...".
void configure_pdo(Bus& bus, NodeId node, const PdoConfig& config, const SdoConfig& sdo = {});

}  // namespace joule::canopen
