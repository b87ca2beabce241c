// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/slave/pdo_slave.hpp"

#include "joule/canopen/little_endian.hpp"

namespace joule::canopen::slave {
namespace {

constexpr std::uint32_t kInvalid = 0x8000'0000U;

std::uint16_t comm_index(bool rx, unsigned n) {
  return static_cast<std::uint16_t>((rx ? od::kRpdoCommunicationBase : od::kTpdoCommunicationBase) + n - 1);
}
std::uint16_t map_index(bool rx, unsigned n) {
  return static_cast<std::uint16_t>((rx ? od::kRpdoMappingBase : od::kTpdoMappingBase) + n - 1);
}

}  // namespace

PdoSlave::PdoSlave(Bus& bus, NodeId node, Dictionary& d) : bus_(bus), node_(node), od_(d) {
  for (bool rx : {true, false}) {
    for (unsigned n = 1; n <= kPdos; ++n) {
      const std::uint16_t comm = comm_index(rx, n), map = map_index(rx, n);
      const std::string kind = std::string(rx ? "RPDO" : "TPDO") + std::to_string(n);
      d.add(comm, 0, kind + " highest sub-index", DataType::kUnsigned8, Access::kReadOnly, rx ? 2 : 5);
      auto& id = d.add(comm, 1, kind + " COB-ID", DataType::kUnsigned32, Access::kReadWrite,
                       rx ? cob::rpdo(n, node) : cob::tpdo(n, node));
      // An 11-bit identifier with bit 31 (invalid) as the only flag joule's slave accepts.
      id.on_write = [](const ObjectEntry& e) -> std::error_code {
        const std::uint32_t v = load_le32(e.value);
        if ((v & 0x3FFF'F800U) != 0) return SdoAbort::kInvalidValue;  // 29-bit or reserved bits
        return {};
      };
      auto& type = d.add(comm, 2, kind + " transmission type", DataType::kUnsigned8, Access::kReadWrite, 254);
      type.on_write = [](const ObjectEntry& e) -> std::error_code {
        const std::uint8_t t = e.value[0];
        return (t <= 240 || t >= 252) ? std::error_code() : std::error_code(SdoAbort::kInvalidValue);
      };
      if (!rx) {
        d.add(comm, 3, kind + " inhibit time", DataType::kUnsigned16, Access::kReadWrite, 0);
        d.add(comm, 5, kind + " event timer", DataType::kUnsigned16, Access::kReadWrite, 0);
      }
      auto& count = d.add(map, 0, kind + " number of mapped objects", DataType::kUnsigned8, Access::kReadWrite, 0);
      count.max = 8;
      count.on_write = [this, rx, n](const ObjectEntry& e) { return check_mapping(map_index(rx, n), e.value[0], rx); };
      for (std::uint8_t s = 1; s <= 8; ++s) {
        auto& entry = d.add(map, s, kind + " mapping entry", DataType::kUnsigned32, Access::kReadWrite, 0);
        entry.on_write = [this, map](const ObjectEntry&) -> std::error_code {
          // Entries change only while the mapping is disabled (sub-index 0 = 0).
          return od_.get_int(map, 0) == 0 ? std::error_code()
                                          : std::error_code(SdoAbort::kDataNotTransferredDeviceState);
        };
      }
    }
  }
}

std::error_code PdoSlave::check_mapping(std::uint16_t map, std::size_t count, bool rx) const {
  unsigned bits = 0;
  for (std::size_t i = 1; i <= count; ++i) {
    const auto entry = static_cast<std::uint32_t>(od_.get_int(map, static_cast<std::uint8_t>(i)));
    const auto index = static_cast<std::uint16_t>(entry >> 16);
    const auto sub = static_cast<std::uint8_t>(entry >> 8);
    const auto length = static_cast<std::uint8_t>(entry);
    const ObjectEntry* o = od_.find(index, sub);
    if (!o) return od_.has_index(index) ? SdoAbort::kSubIndexDoesNotExist : SdoAbort::kObjectDoesNotExist;
    if (!o->pdo_mappable || (rx ? !is_writable(o->access) : !is_readable(o->access)))
      return SdoAbort::kObjectNotMappable;
    if (length != o->value.size() * 8) return SdoAbort::kLengthMismatch;
    bits += length;
  }
  if (bits > 64) return SdoAbort::kPdoLengthExceeded;
  return {};
}

std::uint32_t PdoSlave::cob_id(bool rx, unsigned n) const noexcept {
  // A PDO whose communication parameter the node lacks does not exist: never valid.
  if (od_.find(comm_index(rx, n), 1) == nullptr) return kInvalid;
  return static_cast<std::uint32_t>(od_.get_int(comm_index(rx, n), 1));
}

std::uint8_t PdoSlave::transmission_type(bool rx, unsigned n) const noexcept {
  return static_cast<std::uint8_t>(od_.get_int(comm_index(rx, n), 2));
}

void PdoSlave::apply_rpdo(unsigned n, std::span<const std::uint8_t> data) noexcept {
  const std::uint16_t map = map_index(true, n);
  const auto count = static_cast<std::size_t>(od_.get_int(map, 0));
  std::size_t at = 0;
  for (std::size_t i = 1; i <= count; ++i) {
    const auto entry = static_cast<std::uint32_t>(od_.get_int(map, static_cast<std::uint8_t>(i)));
    ObjectEntry* o = od_.find(static_cast<std::uint16_t>(entry >> 16), static_cast<std::uint8_t>(entry >> 8));
    const std::size_t len = (entry & 0xFFU) / 8;
    if (!o || at + len > data.size()) return;
    std::copy_n(data.begin() + static_cast<std::ptrdiff_t>(at), len, o->value.begin());
    at += len;
  }
  ++stats_.rpdos;
  if (on_rpdo) on_rpdo(n);
  for (std::size_t i = 1; i <= count; ++i) {  // side effects, as an SDO write would have
    const auto entry = static_cast<std::uint32_t>(od_.get_int(map, static_cast<std::uint8_t>(i)));
    ObjectEntry* o = od_.find(static_cast<std::uint16_t>(entry >> 16), static_cast<std::uint8_t>(entry >> 8));
    if (o && o->on_write) (void)o->on_write(*o);
  }
}

void PdoSlave::send_tpdo(unsigned n) noexcept {
  const std::uint32_t id = cob_id(false, n);
  if ((id & kInvalid) != 0) return;
  const std::uint16_t map = map_index(false, n);
  const auto count = static_cast<std::size_t>(od_.get_int(map, 0));
  std::array<std::uint8_t, 8> bytes{};
  std::size_t at = 0;
  for (std::size_t i = 1; i <= count; ++i) {
    const auto entry = static_cast<std::uint32_t>(od_.get_int(map, static_cast<std::uint8_t>(i)));
    ObjectEntry* o = od_.find(static_cast<std::uint16_t>(entry >> 16), static_cast<std::uint8_t>(entry >> 8));
    const std::size_t len = (entry & 0xFFU) / 8;
    if (!o || at + len > bytes.size()) return;
    if (o->on_read) o->on_read(*o);
    std::copy_n(o->value.begin(), len, bytes.begin() + static_cast<std::ptrdiff_t>(at));
    at += len;
  }
  std::error_code ec;
  const Frame f = Frame::data(id & kMaxStandardId, std::span(bytes.data(), at), IdFormat::kStandard, ec);
  if (!ec && !bus_.send(f)) ++stats_.tpdos;
}

bool PdoSlave::on_frame(const Frame& f, TimePoint now, bool operational) noexcept {
  (void)now;
  if (f.kind() != FrameKind::kData || f.extended()) return false;
  if (f.id() == cob::kSync) {
    ++stats_.syncs;
    if (!operational) return true;
    for (unsigned n = 1; n <= kPdos; ++n) {  // synchronous RPDOs take effect at the SYNC
      if (pending_[n - 1].has) {
        pending_[n - 1].has = false;
        apply_rpdo(n, std::span(pending_[n - 1].data.data(), pending_[n - 1].dlc));
      }
    }
    for (unsigned n = 1; n <= kPdos; ++n) {
      const std::uint8_t t = transmission_type(false, n);
      if (t >= 1 && t <= 240 && ++sync_counts_[n - 1] >= t) {
        sync_counts_[n - 1] = 0;
        send_tpdo(n);
      }
    }
    if (ignore_cycles_ > 0) --ignore_cycles_;
    return true;
  }
  for (unsigned n = 1; n <= kPdos; ++n) {
    const std::uint32_t id = cob_id(true, n);
    if ((id & kInvalid) != 0 || f.id() != (id & kMaxStandardId)) continue;
    if (!operational) return true;
    if (ignore_cycles_ > 0) {
      ++stats_.rpdos_ignored;
      return true;
    }
    std::size_t needed = 0;
    const std::uint16_t map = map_index(true, n);
    for (std::int64_t i = 1; i <= od_.get_int(map, 0); ++i) {
      needed += static_cast<std::size_t>(od_.get_int(map, static_cast<std::uint8_t>(i)) & 0xFF) / 8;
    }
    if (f.dlc() < needed) {
      ++stats_.rpdo_length_errors;
      if (on_error) on_error(0x8210);
      return true;
    }
    if (transmission_type(true, n) <= 240) {
      Pending& p = pending_[n - 1];
      p.has = true;
      p.dlc = f.dlc();
      std::copy(f.payload().begin(), f.payload().end(), p.data.begin());
    } else {
      apply_rpdo(n, f.payload());
    }
    return true;
  }
  return false;
}

void PdoSlave::poll(TimePoint now, bool operational) noexcept {
  if (!operational) return;
  for (unsigned n = 1; n <= kPdos; ++n) {
    const std::uint8_t t = transmission_type(false, n);
    const auto timer = std::chrono::milliseconds{od_.get_int(comm_index(false, n), 5)};
    if (t < 254 || timer.count() == 0) continue;
    if (now >= next_event_[n - 1]) {
      send_tpdo(n);
      next_event_[n - 1] = now + timer;
    }
  }
}

void PdoSlave::trigger(unsigned n, bool operational) noexcept {
  if (operational && n >= 1 && n <= kPdos && transmission_type(false, n) >= 254) send_tpdo(n);
}

}  // namespace joule::canopen::slave
