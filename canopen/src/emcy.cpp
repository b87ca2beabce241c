// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/emcy.hpp"

#include <cstdio>

namespace joule::canopen {
namespace {

struct CodeName {
  std::uint16_t code;
  const char* name;
};

// CiA 301 table 21 and the drive codes of CiA 402 (IEC 61800-7-201, annex D) most drives use.
constexpr CodeName kNames[] = {
    {0x0000, "Error reset or no error"},
    {0x1000, "Generic error"},
    {0x2000, "Current"},
    {0x2100, "Current, device input side"},
    {0x2200, "Current inside the device"},
    {0x2300, "Current, device output side"},
    {0x2310, "Continuous over-current"},
    {0x2320, "Short circuit or earth leakage"},
    {0x3000, "Voltage"},
    {0x3100, "Mains voltage"},
    {0x3200, "Voltage inside the device"},
    {0x3210, "DC link over-voltage"},
    {0x3220, "DC link under-voltage"},
    {0x3300, "Output voltage"},
    {0x4000, "Temperature"},
    {0x4100, "Ambient temperature"},
    {0x4200, "Device temperature"},
    {0x4210, "Excess temperature device"},
    {0x4300, "Drive temperature"},
    {0x4310, "Excess temperature drive"},
    {0x5000, "Device hardware"},
    {0x5400, "Power section"},
    {0x6000, "Device software"},
    {0x6100, "Internal software"},
    {0x6200, "User software"},
    {0x6300, "Data set"},
    {0x7000, "Additional modules"},
    {0x7100, "Power"},
    {0x7120, "Motor"},
    {0x7300, "Sensor"},
    {0x7305, "Incremental sensor 1 fault"},
    {0x8000, "Monitoring"},
    {0x8100, "Communication"},
    {0x8110, "CAN overrun (objects lost)"},
    {0x8120, "CAN in error passive mode"},
    {0x8130, "Life guard error or heartbeat error"},
    {0x8140, "Recovered from bus off"},
    {0x8150, "CAN-ID collision"},
    {0x8200, "Protocol error"},
    {0x8210, "PDO not processed due to length error"},
    {0x8220, "PDO length exceeded"},
    {0x8230, "DAM MPDO not processed, destination object not available"},
    {0x8240, "Unexpected SYNC data length"},
    {0x8250, "RPDO timeout"},
    {0x8300, "Torque control"},
    {0x8400, "Velocity speed controller"},
    {0x8500, "Position controller"},
    {0x8600, "Positioning controller"},
    {0x8611, "Following error"},
    {0x8612, "Reference limit"},
    {0x8700, "Sync controller"},
    {0x9000, "External error"},
    {0xF000, "Additional functions"},
    {0xFF00, "Device specific"},
};

const char* find(std::uint16_t code) noexcept {
  for (const CodeName& c : kNames) {
    if (c.code == code) return c.name;
  }
  return nullptr;
}

}  // namespace

bool is_emcy_id(const Frame& frame) noexcept {
  return frame.kind() == FrameKind::kData && !frame.extended() && frame.id() > cob::kEmcyBase &&
         frame.id() <= cob::kEmcyBase + kMaxNodeId;
}

std::optional<Emergency> decode_emcy(const Frame& frame) noexcept {
  if (!is_emcy_id(frame) || frame.dlc() != 8) return std::nullopt;
  Emergency e;
  e.node = static_cast<NodeId>(frame.id() - cob::kEmcyBase);
  e.error_code = static_cast<std::uint16_t>(frame[0] | frame[1] << 8);
  e.error_register = frame[2];
  for (std::size_t i = 0; i < 5; ++i) e.manufacturer[i] = frame[3 + i];
  return e;
}

const char* error_code_name(std::uint16_t code) noexcept {
  for (unsigned mask : {0xFFFFU, 0xFFF0U, 0xFF00U, 0xF000U}) {
    if (const char* n = find(static_cast<std::uint16_t>(code & mask))) return n;
  }
  return "Unknown error code";
}

std::string describe(const Emergency& e) {
  char buffer[160];
  std::snprintf(buffer, sizeof buffer,
                "node %u: EMCY 0x%04X %s, error register 0x%02X, manufacturer %02X %02X %02X %02X %02X", e.node,
                e.error_code, error_code_name(e.error_code), e.error_register, e.manufacturer[0], e.manufacturer[1],
                e.manufacturer[2], e.manufacturer[3], e.manufacturer[4]);
  return buffer;
}

}  // namespace joule::canopen
