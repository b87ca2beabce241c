// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/trace.hpp"

#include <gtest/gtest.h>

#include "joule/canopen/candump_log.hpp"

namespace joule::canopen {
namespace {

TEST(Trace, frames_read_in_canopen_terms) {
  const std::vector<std::pair<const char*, const char*>> cases{
      {"000#0102", "NMT start node 2"},
      {"000#8100", "NMT reset node all nodes"},
      {"000#01", "NMT malformed (DLC 1)"},
      {"080#", "SYNC"},
      {"080#07", "SYNC 7"},
      {"082#1186210000000000",
       "EMCY node 2: EMCY 0x8611 Following error, error register 0x21, manufacturer 00 00 00 00 00"},
      {"082#1186", "EMCY node 2 malformed (DLC 2)"},
      {"182#37060000", "TPDO1 node 2 37 06 00 00"},
      {"202#0F00", "RPDO1 node 2 0F 00"},
      {"482#00", "TPDO4 node 2 00"},
      {"602#4000100000000000", "SDO node 2 <- upload 0x1000:00"},
      {"582#4300100092010200", "SDO node 2 -> upload 0x1000:00 = 92 01 02 00"},
      {"602#2B171000E8030000", "SDO node 2 <- download 0x1017:00 = E8 03"},
      {"582#6017100000000000", "SDO node 2 -> download 0x1017:00 ok"},
      {"582#8000100000000206",
       "SDO node 2 -> abort 0x1000:00: SDO abort 0x06020000: Object does not exist in the object dictionary"},
      {"602#C601200014000000", "SDO node 2 <- block download 0x2001:00, 20 bytes"},
      {"582#4300", "SDO node 2 -> malformed SDO (DLC 2)"},
      {"702#00", "node 2 boot-up"},
      {"702#7F", "node 2 heartbeat pre-operational"},
      {"702#R", "node guarding request to node 2"},
      {"702#33", "heartbeat node 2 unknown state 0x33"},
      {"1A3#AB", "TPDO1 node 35 AB"},
      {"123#AB", "id 0x123 AB"},
      {"7E5#00", "id 0x7E5 00"},
      {"12345678#01", "extended frame (not CANopen) 01"},
      {"20000040#0000000000000000", "bus error: bus-off"},
  };
  for (const auto& [frame, text] : cases) EXPECT_EQ(describe_frame(parse_frame(frame)), text) << frame;
}

}  // namespace
}  // namespace joule::canopen
