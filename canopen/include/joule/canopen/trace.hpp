// SPDX-License-Identifier: Apache-2.0
#pragma once
// A frame in CANopen terms, for `joulectl watch` and logs: "NMT start node 2", "SYNC 3",
// "EMCY node 2 0x8611 Following error ...", "node 2 heartbeat operational",
// "SDO node 2 <- upload 0x1000:00", "SDO node 2 -> abort 0x1000:00: SDO abort 0x06020000: ...",
// "TPDO1 node 2 37 06 00 00". Predefined connection set only.

#include <string>

#include "joule/canopen/frame.hpp"

namespace joule::canopen {

std::string describe_frame(const Frame& frame);

}  // namespace joule::canopen
