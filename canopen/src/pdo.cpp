// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/pdo.hpp"
#include "joule/canopen/hex.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

namespace joule::canopen {

PdoMapping PdoMapping::of(std::initializer_list<MappedObject> objects) {
  if (objects.size() > kMaxObjects) throw std::invalid_argument("a PDO maps at most 8 objects");
  PdoMapping m;
  unsigned bits = 0;
  for (const MappedObject& o : objects) {
    if (o.bits == 0 || o.bits % 8 != 0 || o.bits > 64) {
      throw std::invalid_argument("mapping of " + object_address(o.index, o.sub) + " has " + std::to_string(o.bits) +
                                  " bits: joule maps whole bytes (8..64 bits)");
    }
    bits += o.bits;
    m.objects[m.count++] = o;
  }
  if (bits > 64)
    throw std::invalid_argument("the mapped objects need " + std::to_string(bits) + " bits; a PDO carries 64");
  return m;
}

std::size_t PdoMapping::bytes() const noexcept {
  std::size_t n = 0;
  for (const MappedObject& o : entries()) n += o.bits / 8U;
  return n;
}

std::error_code encode_pdo(const PdoMapping& mapping, std::span<const std::uint64_t> values, std::uint32_t cob_id,
                           Frame& out) noexcept {
  if (values.size() != mapping.count) return std::make_error_code(std::errc::invalid_argument);
  std::array<std::uint8_t, 8> bytes{};
  std::size_t at = 0;
  for (std::size_t i = 0; i < mapping.count; ++i) {
    const std::size_t n = mapping.objects[i].bits / 8U;
    for (std::size_t b = 0; b < n && at < bytes.size(); ++b)
      bytes[at++] = static_cast<std::uint8_t>(values[i] >> (8 * b));
  }
  std::error_code ec;
  out = Frame::data(cob_id, std::span(bytes.data(), at), IdFormat::kStandard, ec);
  return ec;
}

std::error_code decode_pdo(const PdoMapping& mapping, const Frame& frame, std::span<std::uint64_t> values) noexcept {
  if (values.size() < mapping.count) return std::make_error_code(std::errc::invalid_argument);
  if (frame.payload().size() < mapping.bytes()) return std::make_error_code(std::errc::message_size);
  std::size_t at = 0;
  for (std::size_t i = 0; i < mapping.count; ++i) {
    std::uint64_t v = 0;
    const std::size_t n = mapping.objects[i].bits / 8U;
    for (std::size_t b = 0; b < n; ++b) v |= std::uint64_t{frame[at++]} << (8 * b);
    values[i] = v;
  }
  return {};
}

bool valid_transmission_type(std::uint8_t t) noexcept { return t <= 240 || t >= 252; }

std::vector<SdoWrite> pdo_configuration(const PdoConfig& c, NodeId node) {
  if (c.number < 1 || c.number > 512)
    throw std::invalid_argument("PDO number " + std::to_string(c.number) + " is outside 1..512");
  if (!valid_transmission_type(c.transmission_type)) {
    throw std::invalid_argument("transmission type " + std::to_string(c.transmission_type) +
                                " is reserved: use 0, 1..240 (synchronous), 252/253 (RTR) or 254/255 (event)");
  }
  const bool rx = c.direction == PdoDirection::kReceive;
  std::uint32_t cob_id = c.cob_id;
  if (cob_id == 0) {
    if (c.number > 4)
      throw std::invalid_argument("PDO " + std::to_string(c.number) + " has no predefined COB-ID: give one");
    cob_id = rx ? cob::rpdo(c.number, node) : cob::tpdo(c.number, node);
  }
  if (cob_id > kMaxStandardId)
    throw std::invalid_argument("PDO COB-ID " + std::to_string(cob_id) + " is not an 11-bit identifier");
  const auto comm =
      static_cast<std::uint16_t>((rx ? od::kRpdoCommunicationBase : od::kTpdoCommunicationBase) + c.number - 1);
  const auto map = static_cast<std::uint16_t>((rx ? od::kRpdoMappingBase : od::kTpdoMappingBase) + c.number - 1);
  constexpr std::uint32_t kInvalid = 0x8000'0000U;
  std::vector<SdoWrite> w;
  w.push_back({comm, 1, cob_id | kInvalid, 4});
  w.push_back({comm, 2, c.transmission_type, 1});
  if (!rx) w.push_back({comm, 3, c.inhibit_time_100us, 2});
  if (c.event_timer_ms != 0 || !rx) w.push_back({comm, 5, c.event_timer_ms, 2});
  w.push_back({map, 0, 0, 1});
  for (std::size_t i = 0; i < c.mapping.count; ++i) {
    w.push_back({map, static_cast<std::uint8_t>(i + 1), mapping_entry(c.mapping.objects[i]), 4});
  }
  w.push_back({map, 0, static_cast<std::uint32_t>(c.mapping.count), 1});
  w.push_back({comm, 1, cob_id, 4});
  return w;
}

std::error_code perform(Bus& bus, NodeId node, const SdoWrite& w, const SdoConfig& sdo) {
  std::array<std::uint8_t, 4> bytes{};
  for (std::size_t i = 0; i < w.size && i < bytes.size(); ++i) bytes[i] = static_cast<std::uint8_t>(w.value >> (8 * i));
  return sdo_download(bus, node, w.index, w.sub, std::span(bytes.data(), std::min<std::size_t>(w.size, 4)), sdo,
                      SdoMode::kSegmented);
}

std::string describe_failure(const SdoWrite& w, const std::error_code& ec) {
  return "writing " + object_address(w.index, w.sub) + " = " + hex(w.value, 1) + ": " + ec.message();
}

void configure_pdo(Bus& bus, NodeId node, const PdoConfig& config, const SdoConfig& sdo) {
  const std::string name = std::string(config.direction == PdoDirection::kReceive ? "RPDO" : "TPDO") +
                           std::to_string(config.number) + " of node " + std::to_string(node);
  for (const SdoWrite& w : pdo_configuration(config, node)) {
    if (std::error_code ec = perform(bus, node, w, sdo))
      throw std::system_error(ec, name + ": " + describe_failure(w, ec));
  }
}

}  // namespace joule::canopen
