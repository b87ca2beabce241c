// SPDX-License-Identifier: Apache-2.0
#pragma once
// The slave's PDOs (CiA 301, 7.2.2): RPDO and TPDO 1-4 with their communication (0x1400-0x1403,
// 0x1800-0x1803) and mapping (0x1600-0x1603, 0x1A00-0x1A03) objects in the dictionary, mapping
// that a master can change over SDO in the standard's order (and is refused otherwise), the SYNC
// consumer, synchronous (1-240, 0) and event-driven (254/255) transmission. Only in Operational.

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/slave/dictionary.hpp"

namespace joule::canopen::slave {

struct PdoSlaveStats {
  std::uint64_t syncs = 0;
  std::uint64_t rpdos = 0;
  std::uint64_t tpdos = 0;
  std::uint64_t rpdo_length_errors = 0;
  std::uint64_t rpdos_ignored = 0;  // fault injection
};

class PdoSlave {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;
  static constexpr unsigned kPdos = 4;

  // Adds the communication and mapping objects of RPDO/TPDO 1-4 with the predefined COB-IDs
  // (valid) and transmission type 254, and no mapping.
  PdoSlave(Bus& bus, NodeId node, Dictionary& dictionary);

  // SYNC and RPDO frames; true when consumed. `operational`: the node's NMT state allows PDOs.
  bool on_frame(const Frame& frame, TimePoint now, bool operational) noexcept;
  // Event timers of event-driven TPDOs.
  void poll(TimePoint now, bool operational) noexcept;
  // An application event for event-driven TPDO `n` (1-4).
  void trigger(unsigned n, bool operational) noexcept;

  // Fault injection: RPDOs are dropped for the next `count` SYNC cycles.
  void ignore_rpdos_for(std::uint32_t count) noexcept { ignore_cycles_ = count; }
  // Reports a PDO length error as an EMCY error code (0x8210).
  std::function<void(std::uint16_t)> on_error;
  // After an RPDO's values were stored (before the dictionary's write hooks ran).
  std::function<void(unsigned)> on_rpdo;
  const PdoSlaveStats& stats() const noexcept { return stats_; }

 private:
  struct Pending {
    bool has = false;
    std::array<std::uint8_t, 8> data{};
    std::uint8_t dlc = 0;
  };
  void apply_rpdo(unsigned n, std::span<const std::uint8_t> data) noexcept;
  void send_tpdo(unsigned n) noexcept;
  std::uint32_t cob_id(bool rx, unsigned n) const noexcept;
  std::uint8_t transmission_type(bool rx, unsigned n) const noexcept;
  std::error_code check_mapping(std::uint16_t mapping_index, std::size_t count, bool rx) const;

  Bus& bus_;
  NodeId node_;
  Dictionary& od_;
  std::array<Pending, kPdos> pending_{};
  std::array<std::uint32_t, kPdos> sync_counts_{};
  std::array<TimePoint, kPdos> next_event_{};
  std::uint32_t ignore_cycles_ = 0;
  PdoSlaveStats stats_{};
};

}  // namespace joule::canopen::slave
