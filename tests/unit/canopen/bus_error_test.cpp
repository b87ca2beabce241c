// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/bus_error.hpp"

#include <linux/can/error.h>

#include <gtest/gtest.h>

#include <array>

namespace joule::canopen {
namespace {

Frame error_frame(std::uint32_t cls, std::array<std::uint8_t, 8> d) { return Frame::error(cls, d); }

TEST(BusError, data_frames_are_not_bus_errors) { EXPECT_FALSE(decode_bus_error(Frame::data(0x123, {}))); }

TEST(BusError, bus_off_is_the_most_severe_state) {
  const auto e = decode_bus_error(error_frame(CAN_ERR_BUSOFF | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_PASSIVE}));
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->bus_off);
  EXPECT_TRUE(e->tx_passive);
  EXPECT_EQ(e->state(), ControllerState::kBusOff);
  EXPECT_EQ(describe(*e), "bus-off; controller: tx error-passive");
}

TEST(BusError, controller_warning_and_passive_with_counters) {
  const auto e = decode_bus_error(error_frame(
      CAN_ERR_CRTL | CAN_ERR_CNT, {0, CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 3, 130}));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->state(), ControllerState::kPassive);
  EXPECT_EQ(e->rx_error_count, 130);
  EXPECT_EQ(describe(*e), "controller: rx error-warning rx error-passive; tec=3 rec=130");
}

TEST(BusError, lost_arbitration_names_the_bit) {
  const auto e = decode_bus_error(error_frame(CAN_ERR_LOSTARB, {5}));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->lost_arbitration_bit, 5);
  EXPECT_EQ(describe(*e), "lost arbitration at bit 5");
  EXPECT_EQ(describe(*decode_bus_error(error_frame(CAN_ERR_LOSTARB, {0}))), "lost arbitration");
}

TEST(BusError, tx_timeout_no_ack_and_protocol_violations) {
  const auto e = decode_bus_error(
      error_frame(CAN_ERR_TX_TIMEOUT | CAN_ERR_ACK | CAN_ERR_PROT, {0, 0, CAN_ERR_PROT_BIT, CAN_ERR_PROT_LOC_ACK}));
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->tx_timeout);
  EXPECT_TRUE(e->no_ack);
  EXPECT_FALSE(e->state());
  EXPECT_EQ(describe(*e), "TX timeout; protocol violation (type 0x01, location 25); no ACK on transmission");
}

TEST(BusError, restart_returns_to_error_active) {
  const auto e = decode_bus_error(error_frame(CAN_ERR_RESTARTED, {}));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->state(), ControllerState::kActive);
  EXPECT_STREQ(to_string(*e->state()), "error-active");
}

}  // namespace
}  // namespace joule::canopen
