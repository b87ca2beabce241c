// SPDX-License-Identifier: Apache-2.0
#pragma once
// CiA 301 names in one place: function codes and COB-IDs of the predefined connection set, NMT
// commands and states, and the communication objects of the object dictionary.

#include <cstddef>
#include <cstdint>

namespace joule::canopen {

using NodeId = std::uint8_t;  // 1..127; 0 addresses all nodes in NMT commands
inline constexpr NodeId kMaxNodeId = 127;
constexpr bool valid_node_id(unsigned id) noexcept { return id >= 1 && id <= kMaxNodeId; }

// COB-IDs of the predefined connection set (CiA 301, 7.3.5).
namespace cob {
inline constexpr std::uint32_t kNmt = 0x000;
inline constexpr std::uint32_t kSync = 0x080;
inline constexpr std::uint32_t kEmcyBase = 0x080;          // + node
inline constexpr std::uint32_t kTpdo1Base = 0x180;         // + node; TPDO2 0x280, TPDO3 0x380, TPDO4 0x480
inline constexpr std::uint32_t kRpdo1Base = 0x200;         // + node; RPDO2 0x300, RPDO3 0x400, RPDO4 0x500
inline constexpr std::uint32_t kSdoTxBase = 0x580;         // server -> client, + node
inline constexpr std::uint32_t kSdoRxBase = 0x600;         // client -> server, + node
inline constexpr std::uint32_t kHeartbeatBase = 0x700;     // NMT error control, + node
inline constexpr std::uint32_t kFunctionCodeMask = 0x780;  // the 4-bit function code of an 11-bit COB-ID

constexpr std::uint32_t emcy(NodeId n) noexcept { return kEmcyBase + n; }
constexpr std::uint32_t tpdo(unsigned pdo, NodeId n) noexcept { return kTpdo1Base + 0x100U * (pdo - 1) + n; }
constexpr std::uint32_t rpdo(unsigned pdo, NodeId n) noexcept { return kRpdo1Base + 0x100U * (pdo - 1) + n; }
constexpr std::uint32_t sdo_tx(NodeId n) noexcept { return kSdoTxBase + n; }
constexpr std::uint32_t sdo_rx(NodeId n) noexcept { return kSdoRxBase + n; }
constexpr std::uint32_t heartbeat(NodeId n) noexcept { return kHeartbeatBase + n; }
// The function code's range, node 1..127 (node 0 is not a node's COB-ID).
constexpr bool in_range(std::uint32_t id, std::uint32_t base) noexcept { return id > base && id <= base + kMaxNodeId; }
constexpr bool is_sdo_rx(std::uint32_t id) noexcept { return in_range(id, kSdoRxBase); }
constexpr bool is_sdo_tx(std::uint32_t id) noexcept { return in_range(id, kSdoTxBase); }
constexpr bool is_heartbeat(std::uint32_t id) noexcept { return in_range(id, kHeartbeatBase); }
}  // namespace cob

// SDO command bytes (CiA 301, 7.2.4.3): the command specifier in bits 7..5, then per service the
// toggle (bit 4), the unused bytes n, expedited e (bit 1) and size indicated s (bit 0). Block
// transfers (CiA 301, 7.2.4.3.9-15) carry sub-commands and a CRC flag in the low bits, and their
// data segments a sequence number 1..127 with bit 7 set on the last.
namespace sdo {
inline constexpr std::uint8_t kSpecifierMask = 0xE0;
inline constexpr std::uint8_t kAbort = 0x80;  // abort transfer, either side
// client command specifiers (ccs << 5)
inline constexpr std::uint8_t kCcsDownloadSegment = 0x00;
inline constexpr std::uint8_t kCcsDownloadInitiate = 0x20;
inline constexpr std::uint8_t kCcsUploadInitiate = 0x40;
inline constexpr std::uint8_t kCcsUploadSegment = 0x60;
inline constexpr std::uint8_t kCcsBlockUpload = 0xA0;
inline constexpr std::uint8_t kCcsBlockDownload = 0xC0;
// server command specifiers (scs << 5)
inline constexpr std::uint8_t kScsUploadSegment = 0x00;
inline constexpr std::uint8_t kScsDownloadSegment = 0x20;
inline constexpr std::uint8_t kScsUploadInitiate = 0x40;
inline constexpr std::uint8_t kScsDownloadInitiate = 0x60;
inline constexpr std::uint8_t kScsBlockDownload = 0xA0;
inline constexpr std::uint8_t kScsBlockUpload = 0xC0;
// the low bits
inline constexpr std::uint8_t kToggle = 0x10;
inline constexpr std::uint8_t kExpedited = 0x02;
inline constexpr std::uint8_t kSizeIndicated = 0x01;
inline constexpr std::uint8_t kNoMoreSegments = 0x01;      // c, in a segment's command byte
inline constexpr std::uint8_t kBlockCrc = 0x04;            // cc / sc: CRC supported
inline constexpr std::uint8_t kBlockSizeIndicated = 0x02;  // s, in a block download initiate
inline constexpr std::uint8_t kBlockEnd = 0x01;            // cs/ss 1: end of a block download or upload
inline constexpr std::uint8_t kBlockUploadStart = 0x03;    // cs 3
inline constexpr std::uint8_t kBlockAck = 0x02;            // cs/ss 2: a block's acknowledgement
inline constexpr std::uint8_t kLastBlockSegment = 0x80;    // bit 7 of a block data segment
constexpr std::uint8_t unused_bytes(std::size_t n, unsigned shift) noexcept {
  return static_cast<std::uint8_t>(n << shift);
}
}  // namespace sdo

// NMT module control command specifiers (CiA 301, 7.2.8.3.1).
enum class NmtCommand : std::uint8_t {
  kStart = 0x01,
  kStop = 0x02,
  kEnterPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};

// NMT states as heartbeat and node guarding report them (CiA 301, 7.2.8.3.2).
enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};

// Communication profile objects (CiA 301, 7.5.2).
namespace od {
inline constexpr std::uint16_t kDeviceType = 0x1000;
inline constexpr std::uint16_t kErrorRegister = 0x1001;
inline constexpr std::uint16_t kPreDefinedErrorField = 0x1003;
inline constexpr std::uint16_t kCobIdSync = 0x1005;
inline constexpr std::uint16_t kCommunicationCyclePeriod = 0x1006;
inline constexpr std::uint16_t kManufacturerDeviceName = 0x1008;
inline constexpr std::uint16_t kManufacturerHardwareVersion = 0x1009;
inline constexpr std::uint16_t kManufacturerSoftwareVersion = 0x100A;
inline constexpr std::uint16_t kCobIdEmcy = 0x1014;
inline constexpr std::uint16_t kInhibitTimeEmcy = 0x1015;
inline constexpr std::uint16_t kConsumerHeartbeatTime = 0x1016;
inline constexpr std::uint16_t kProducerHeartbeatTime = 0x1017;
inline constexpr std::uint16_t kIdentityObject = 0x1018;
inline constexpr std::uint16_t kRpdoCommunicationBase = 0x1400;
inline constexpr std::uint16_t kRpdoMappingBase = 0x1600;
inline constexpr std::uint16_t kTpdoCommunicationBase = 0x1800;
inline constexpr std::uint16_t kTpdoMappingBase = 0x1A00;
}  // namespace od

}  // namespace joule::canopen
