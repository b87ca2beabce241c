// SPDX-License-Identifier: Apache-2.0
#pragma once
// Decoding of SocketCAN error frames (linux/can/error.h) into what an operator needs to know:
// is the controller bus-off or error-passive, did a transmission time out, was arbitration lost.

#include <cstdint>
#include <optional>
#include <string>

#include "joule/canopen/frame.hpp"

namespace joule::canopen {

// The controller's fault confinement state (ISO 11898-1), as far as error frames tell it.
enum class ControllerState : std::uint8_t { kActive, kWarning, kPassive, kBusOff };
const char* to_string(ControllerState state) noexcept;

struct BusError {
  // Classes (CAN_ERR_* in the identifier).
  bool tx_timeout = false;
  bool lost_arbitration = false;
  bool controller_problem = false;
  bool protocol_violation = false;
  bool transceiver_problem = false;
  bool no_ack = false;
  bool bus_off = false;
  bool bus_error = false;
  bool restarted = false;
  bool counters_valid = false;  // CAN_ERR_CNT: tx/rx error counters are in data[6], data[7]

  std::optional<std::uint8_t> lost_arbitration_bit;  // data[0], when the driver knows it

  // Controller details (data[1]).
  bool rx_overflow = false;
  bool tx_overflow = false;
  bool rx_warning = false;
  bool tx_warning = false;
  bool rx_passive = false;
  bool tx_passive = false;
  bool back_to_active = false;

  std::uint8_t protocol_type = 0;      // data[2], CAN_ERR_PROT_*
  std::uint8_t protocol_location = 0;  // data[3], CAN_ERR_PROT_LOC_*
  std::uint8_t transceiver = 0;        // data[4], CAN_ERR_TRX_*
  std::uint8_t tx_error_count = 0;     // data[6]
  std::uint8_t rx_error_count = 0;     // data[7]

  // The most severe state this frame reports, if it reports one.
  std::optional<ControllerState> state() const noexcept;
};

// Nothing is returned for a frame that is not an error frame.
std::optional<BusError> decode_bus_error(const Frame& frame) noexcept;

// "bus-off; controller: tx error-passive; tec=128 rec=0"
std::string describe(const BusError& error);

}  // namespace joule::canopen
