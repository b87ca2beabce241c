// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/trace.hpp"

#include <cstdio>

#include "joule/canopen/bus_error.hpp"
#include "joule/canopen/cia301.hpp"
#include "joule/canopen/data_type.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/canopen/little_endian.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/sdo_abort.hpp"

namespace joule::canopen {
namespace {

std::string domain_text(std::span<const std::uint8_t> bytes) { return format_value(DataType::kDomain, bytes); }

std::string multiplexer(const Frame& f) { return object_address(static_cast<std::uint16_t>(f[1] | f[2] << 8), f[3]); }

std::uint32_t le32(const Frame& f) { return load_le32(f.payload().subspan(4)); }

std::string describe_sdo(const Frame& f, bool request) {
  if (f.dlc() != 8) return "malformed SDO (DLC " + std::to_string(f.dlc()) + ")";
  const std::uint8_t b0 = f[0];
  const std::uint8_t cs = b0 >> 5;
  if (b0 == sdo::kAbort) return "abort " + multiplexer(f) + ": " + to_string(static_cast<SdoAbort>(le32(f)));
  auto expedited_data = [&] {
    const std::size_t n = (b0 & 0x01) != 0 ? 4U - ((b0 >> 2) & 3U) : 4U;
    return domain_text(f.payload().subspan(4, n));
  };
  if (request) {
    switch (cs) {
      case 1:
        if ((b0 & 0x02) != 0) return "download " + multiplexer(f) + " = " + expedited_data();
        return "download " + multiplexer(f) + ", " + std::to_string(le32(f)) + " bytes follow";
      case 0: return "download segment, " + std::to_string(7 - ((b0 >> 1) & 7)) + " bytes" + ((b0 & 1) ? ", last" : "");
      case 2: return "upload " + multiplexer(f);
      case 3: return std::string("upload segment request, toggle ") + ((b0 & 0x10) ? "1" : "0");
      case 6:
        return (b0 & 1) ? "block download end"
                        : "block download " + multiplexer(f) + ", " + std::to_string(le32(f)) + " bytes";
      case 5:
        if ((b0 & 3) == 0) return "block upload " + multiplexer(f) + ", blksize " + std::to_string(f[4]);
        if ((b0 & 3) == 2) return "block upload ack " + std::to_string(f[1]) + ", blksize " + std::to_string(f[2]);
        return (b0 & 3) == 3 ? "block upload start" : "block upload end";
      default: return "unknown command specifier 0x" + domain_text(f.payload().subspan(0, 1));
    }
  }
  switch (cs) {
    case 2:
      if ((b0 & 0x02) != 0) return "upload " + multiplexer(f) + " = " + expedited_data();
      return "upload " + multiplexer(f) + ", " + std::to_string(le32(f)) + " bytes follow";
    case 3: return "download " + multiplexer(f) + " ok";
    case 0: return "upload segment, " + std::to_string(7 - ((b0 >> 1) & 7)) + " bytes" + ((b0 & 1) ? ", last" : "");
    case 1: return std::string("download segment ok, toggle ") + ((b0 & 0x10) ? "1" : "0");
    case 5:
      if ((b0 & 3) == 0) return "block download " + multiplexer(f) + " ok, blksize " + std::to_string(f[4]);
      if ((b0 & 3) == 2) return "block ack " + std::to_string(f[1]) + ", blksize " + std::to_string(f[2]);
      return "block download end ok";
    case 6:
      return (b0 & 1) ? "block upload end"
                      : "block upload " + multiplexer(f) + ", " + std::to_string(le32(f)) + " bytes";
    default: return "segment 0x" + domain_text(f.payload().subspan(0, 1));
  }
}

}  // namespace

std::string describe_frame(const Frame& f) {
  if (f.is_error()) {
    const auto e = decode_bus_error(f);
    return "bus error: " + (e ? describe(*e) : std::string("?"));
  }
  if (f.extended()) return "extended frame (not CANopen) " + domain_text(f.payload());
  const std::uint32_t id = f.id();
  const unsigned node = id & 0x7F;
  const std::string n = std::to_string(node);
  if (id == cob::kNmt) {
    if (f.dlc() != 2) return "NMT malformed (DLC " + std::to_string(f.dlc()) + ")";
    const std::string target = f[1] == 0 ? "all nodes" : "node " + std::to_string(f[1]);
    switch (f[0]) {
      case 0x01:
      case 0x02:
      case 0x80:
      case 0x81:
      case 0x82: return "NMT " + std::string(to_string(static_cast<NmtCommand>(f[0]))) + " " + target;
      default: return "NMT unknown command 0x" + domain_text(f.payload().subspan(0, 1)) + " " + target;
    }
  }
  if (id == cob::kSync) return f.dlc() == 0 ? "SYNC" : "SYNC " + std::to_string(f[0]);
  if (is_emcy_id(f)) {
    const auto e = decode_emcy(f);
    return e ? "EMCY " + describe(*e) : "EMCY node " + n + " malformed (DLC " + std::to_string(f.dlc()) + ")";
  }
  if (id == 0x100) return "TIME " + domain_text(f.payload());
  if (id > 0x180 && id < 0x580 && node != 0) {
    const unsigned fc = id & 0x780;
    const bool tx = (fc - 0x180) % 0x100 == 0;
    const unsigned number = (fc - (tx ? 0x180 : 0x200)) / 0x100 + 1;
    return (tx ? "TPDO" : "RPDO") + std::to_string(number) + " node " + n +
           (f.is_remote() ? " request" : " " + domain_text(f.payload()));
  }
  if (id > cob::kSdoTxBase && id <= cob::kSdoTxBase + kMaxNodeId)
    return "SDO node " + n + " -> " + describe_sdo(f, false);
  if (id > cob::kSdoRxBase && id <= cob::kSdoRxBase + kMaxNodeId)
    return "SDO node " + n + " <- " + describe_sdo(f, true);
  if (id > cob::kHeartbeatBase && id <= cob::kHeartbeatBase + kMaxNodeId) {
    if (f.is_remote()) return "node guarding request to node " + n;
    if (f.dlc() != 1) return "heartbeat node " + n + " malformed (DLC " + std::to_string(f.dlc()) + ")";
    const unsigned s = f[0] & 0x7F;
    if (s == 0) return "node " + n + " boot-up";
    if (s == 0x04 || s == 0x05 || s == 0x7F)
      return "node " + n + " heartbeat " + std::string(to_string(static_cast<NmtState>(s)));
    return "heartbeat node " + n + " unknown state 0x" + domain_text(f.payload());
  }
  return "id " + cob_id_hex(id) + " " + domain_text(f.payload());
}

}  // namespace joule::canopen
