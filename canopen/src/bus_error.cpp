// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/bus_error.hpp"

#include <linux/can/error.h>

#include <vector>

namespace joule::canopen {

const char* to_string(ControllerState state) noexcept {
  switch (state) {
    case ControllerState::kActive: return "error-active";
    case ControllerState::kWarning: return "error-warning";
    case ControllerState::kPassive: return "error-passive";
    case ControllerState::kBusOff: return "bus-off";
  }
  return "unknown";
}

std::optional<ControllerState> BusError::state() const noexcept {
  if (bus_off) return ControllerState::kBusOff;
  if (rx_passive || tx_passive) return ControllerState::kPassive;
  if (rx_warning || tx_warning) return ControllerState::kWarning;
  if (back_to_active || restarted) return ControllerState::kActive;
  return std::nullopt;
}

std::optional<BusError> decode_bus_error(const Frame& frame) noexcept {
  if (!frame.is_error()) return std::nullopt;
  const std::uint32_t c = frame.id();
  BusError e;
  e.tx_timeout = (c & CAN_ERR_TX_TIMEOUT) != 0;
  e.lost_arbitration = (c & CAN_ERR_LOSTARB) != 0;
  e.controller_problem = (c & CAN_ERR_CRTL) != 0;
  e.protocol_violation = (c & CAN_ERR_PROT) != 0;
  e.transceiver_problem = (c & CAN_ERR_TRX) != 0;
  e.no_ack = (c & CAN_ERR_ACK) != 0;
  e.bus_off = (c & CAN_ERR_BUSOFF) != 0;
  e.bus_error = (c & CAN_ERR_BUSERROR) != 0;
  e.restarted = (c & CAN_ERR_RESTARTED) != 0;
#ifdef CAN_ERR_CNT
  e.counters_valid = (c & CAN_ERR_CNT) != 0;
#endif
  if (e.lost_arbitration && frame[0] != CAN_ERR_LOSTARB_UNSPEC) e.lost_arbitration_bit = frame[0];
  if (e.controller_problem) {
    const std::uint8_t d = frame[1];
    e.rx_overflow = (d & CAN_ERR_CRTL_RX_OVERFLOW) != 0;
    e.tx_overflow = (d & CAN_ERR_CRTL_TX_OVERFLOW) != 0;
    e.rx_warning = (d & CAN_ERR_CRTL_RX_WARNING) != 0;
    e.tx_warning = (d & CAN_ERR_CRTL_TX_WARNING) != 0;
    e.rx_passive = (d & CAN_ERR_CRTL_RX_PASSIVE) != 0;
    e.tx_passive = (d & CAN_ERR_CRTL_TX_PASSIVE) != 0;
    e.back_to_active = (d & CAN_ERR_CRTL_ACTIVE) != 0;
  }
  e.protocol_type = frame[2];
  e.protocol_location = frame[3];
  e.transceiver = frame[4];
  e.tx_error_count = frame[6];
  e.rx_error_count = frame[7];
  return e;
}

std::string describe(const BusError& e) {
  std::vector<std::string> parts;
  if (e.bus_off) parts.emplace_back("bus-off");
  if (e.restarted) parts.emplace_back("controller restarted");
  if (e.tx_timeout) parts.emplace_back("TX timeout");
  if (e.lost_arbitration) {
    parts.emplace_back(e.lost_arbitration_bit ? "lost arbitration at bit " + std::to_string(*e.lost_arbitration_bit)
                                              : std::string("lost arbitration"));
  }
  if (e.controller_problem) {
    std::string s = "controller:";
    if (e.rx_overflow) s += " rx overflow";
    if (e.tx_overflow) s += " tx overflow";
    if (e.rx_warning) s += " rx error-warning";
    if (e.tx_warning) s += " tx error-warning";
    if (e.rx_passive) s += " rx error-passive";
    if (e.tx_passive) s += " tx error-passive";
    if (e.back_to_active) s += " back to error-active";
    if (s == "controller:") s += " unspecified problem";
    parts.push_back(s);
  }
  if (e.protocol_violation) {
    parts.push_back("protocol violation (type 0x" +
                    [&] {
                      char b[8];
                      std::snprintf(b, sizeof b, "%02X", e.protocol_type);
                      return std::string(b);
                    }() +
                    ", location " + std::to_string(e.protocol_location) + ")");
  }
  if (e.transceiver_problem) parts.emplace_back("transceiver problem");
  if (e.no_ack) parts.emplace_back("no ACK on transmission");
  if (e.bus_error) parts.emplace_back("bus error");
  if (e.counters_valid || e.tx_error_count != 0 || e.rx_error_count != 0) {
    parts.push_back("tec=" + std::to_string(e.tx_error_count) + " rec=" + std::to_string(e.rx_error_count));
  }
  if (parts.empty()) return "error frame without a known class";
  std::string out = parts.front();
  for (std::size_t i = 1; i < parts.size(); ++i) out += "; " + parts[i];
  return out;
}

}  // namespace joule::canopen
