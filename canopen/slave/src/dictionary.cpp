// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/slave/dictionary.hpp"
#include "joule/canopen/hex.hpp"

#include <cstdio>
#include <stdexcept>

namespace joule::canopen::slave {
namespace {

constexpr std::uint32_t key(std::uint16_t index, std::uint8_t sub) noexcept { return std::uint32_t{index} << 8 | sub; }

std::int64_t to_int(DataType type, std::span<const std::uint8_t> bytes) noexcept {
  std::uint64_t raw = 0;
  for (std::size_t i = 0; i < bytes.size() && i < 8; ++i) raw |= std::uint64_t{bytes[i]} << (8 * i);
  const auto bits = bit_size(type).value_or(64);
  if (is_signed(type) && bits < 64) {
    const unsigned shift = 64 - bits;
    return static_cast<std::int64_t>(raw << shift) >> shift;
  }
  return static_cast<std::int64_t>(raw);
}

std::vector<std::uint8_t> from_int(DataType type, std::int64_t v) {
  const std::size_t n = std::max<std::size_t>(1, bit_size(type).value_or(32) / 8);
  std::vector<std::uint8_t> out(n);
  const auto raw = static_cast<std::uint64_t>(v);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<std::uint8_t>(raw >> (8 * i));
  return out;
}

bool fixed_size(DataType type) { return bit_size(type).has_value(); }

}  // namespace

ObjectEntry& Dictionary::add(ObjectEntry entry) {
  const std::string where = object_address(entry.index, entry.sub);
  if (entries_.count(key(entry.index, entry.sub)) != 0)
    throw std::invalid_argument("object " + where + " defined twice");
  if (const auto bits = bit_size(entry.type); bits && entry.value.size() != std::max(1U, *bits / 8)) {
    throw std::invalid_argument("object " + where + ": a " + to_string(entry.type) + " value has " +
                                std::to_string(std::max(1U, *bits / 8)) + " bytes");
  }
  const auto k = key(entry.index, entry.sub);
  auto& stored = entries_[k];
  stored.default_value = entry.value;
  stored.entry = std::move(entry);
  return stored.entry;
}

ObjectEntry& Dictionary::add(std::uint16_t index, std::uint8_t sub, std::string name, DataType type, Access access,
                             std::int64_t value, bool pdo_mappable) {
  ObjectEntry e;
  e.index = index;
  e.sub = sub;
  e.name = std::move(name);
  e.type = type;
  e.access = access;
  e.pdo_mappable = pdo_mappable;
  e.value = from_int(type, value);
  return add(std::move(e));
}

bool Dictionary::has_index(std::uint16_t index) const noexcept {
  const auto it = entries_.lower_bound(key(index, 0));
  return it != entries_.end() && (it->first >> 8) == index;
}

ObjectEntry* Dictionary::find(std::uint16_t index, std::uint8_t sub) noexcept {
  const auto it = entries_.find(key(index, sub));
  return it == entries_.end() ? nullptr : &it->second.entry;
}

const ObjectEntry* Dictionary::find(std::uint16_t index, std::uint8_t sub) const noexcept {
  const auto it = entries_.find(key(index, sub));
  return it == entries_.end() ? nullptr : &it->second.entry;
}

std::int64_t Dictionary::get_int(std::uint16_t index, std::uint8_t sub) const noexcept {
  const ObjectEntry* e = find(index, sub);
  return e ? to_int(e->type, e->value) : 0;
}

bool Dictionary::set_int(std::uint16_t index, std::uint8_t sub, std::int64_t value) noexcept {
  ObjectEntry* e = find(index, sub);
  if (!e || !fixed_size(e->type)) return false;
  const auto raw = static_cast<std::uint64_t>(value);
  for (std::size_t i = 0; i < e->value.size(); ++i) e->value[i] = static_cast<std::uint8_t>(raw >> (8 * i));
  return true;
}

std::error_code Dictionary::read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out) {
  ObjectEntry* e = find(index, sub);
  if (!e) return has_index(index) ? SdoAbort::kSubIndexDoesNotExist : SdoAbort::kObjectDoesNotExist;
  if (!is_readable(e->access)) return SdoAbort::kReadOfWriteOnly;
  if (e->on_read) e->on_read(*e);
  out = e->value;
  return {};
}

std::error_code Dictionary::write(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data) {
  ObjectEntry* e = find(index, sub);
  if (!e) return has_index(index) ? SdoAbort::kSubIndexDoesNotExist : SdoAbort::kObjectDoesNotExist;
  if (!is_writable(e->access)) return SdoAbort::kWriteOfReadOnly;
  if (fixed_size(e->type)) {
    if (data.size() > e->value.size()) return SdoAbort::kLengthTooHigh;
    if (data.size() < e->value.size()) return SdoAbort::kLengthTooLow;
    const std::int64_t v = to_int(e->type, data);
    if (e->min &&
        (is_signed(e->type) ? v < *e->min : static_cast<std::uint64_t>(v) < static_cast<std::uint64_t>(*e->min))) {
      return SdoAbort::kValueTooLow;
    }
    if (e->max &&
        (is_signed(e->type) ? v > *e->max : static_cast<std::uint64_t>(v) > static_cast<std::uint64_t>(*e->max))) {
      return SdoAbort::kValueTooHigh;
    }
  }
  std::vector<std::uint8_t> old = std::move(e->value);
  e->value.assign(data.begin(), data.end());
  if (e->on_write) {
    if (std::error_code ec = e->on_write(*e)) {
      e->value = std::move(old);
      return ec;
    }
  }
  return {};
}

void Dictionary::reset(std::uint16_t first, std::uint16_t last) {
  for (auto& [k, stored] : entries_) {
    const auto index = static_cast<std::uint16_t>(k >> 8);
    if (index >= first && index <= last) stored.entry.value = stored.default_value;
  }
}

}  // namespace joule::canopen::slave

namespace joule::canopen::slave {

void write_eds(std::ostream& out, const Dictionary& d, const std::string& product, const std::string& vendor) {
  std::map<std::uint16_t, std::vector<std::pair<const ObjectEntry*, std::vector<std::uint8_t>>>> by_index;
  d.for_each([&](const ObjectEntry& e, const std::vector<std::uint8_t>& def) {
    by_index[e.index].push_back({&e, def});
  });
  out << "; Generated from the object dictionary by joule (canopen::write_eds)\n"
      << "[FileInfo]\nFileName=" << product << ".eds\nFileVersion=1\nDescription=" << product << "\n\n"
      << "[DeviceInfo]\nVendorName=" << vendor << "\nProductName=" << product << "\n";
  // The identity (0x1018:1-3) as DS 306 names it, so that a master can check a node against it.
  const std::pair<const char*, std::uint8_t> identity[] = {
      {"VendorNumber", 1}, {"ProductNumber", 2}, {"RevisionNumber", 3}};
  for (const auto& [key, sub] : identity) {
    if (d.find(od::kIdentityObject, sub) == nullptr) continue;
    out << key << "=" << hex32(static_cast<std::uint32_t>(d.get_int(od::kIdentityObject, sub))) << "\n";
  }
  out << "BaudRate_125=1\nBaudRate_250=1\n"
      << "BaudRate_500=1\nBaudRate_1000=1\nSimpleBootUpSlave=1\nGranularity=8\nNrOfRXPDO=4\nNrOfTXPDO=4\n\n";
  std::vector<std::uint16_t> mandatory, optional, manufacturer;
  for (const auto& [index, _] : by_index) {
    if (index == 0x1000 || index == 0x1001 || index == 0x1018)
      mandatory.push_back(index);
    else if (index >= 0x2000 && index < 0x6000)
      manufacturer.push_back(index);
    else
      optional.push_back(index);
  }
  auto list = [&](const char* name, const std::vector<std::uint16_t>& v) {
    out << "[" << name << "]\nSupportedObjects=" << v.size() << "\n";
    for (std::size_t i = 0; i < v.size(); ++i) out << i + 1 << "=" << hex16(v[i]) << "\n";
    out << "\n";
  };
  list("MandatoryObjects", mandatory);
  list("OptionalObjects", optional);
  list("ManufacturerObjects", manufacturer);
  auto value_text = [](const ObjectEntry& e, const std::vector<std::uint8_t>& def) {
    if (e.type == DataType::kVisibleString) return std::string(def.begin(), def.end());
    if (e.type == DataType::kReal32 || e.type == DataType::kReal64) return format_value(e.type, def);
    std::uint64_t raw = 0;
    for (std::size_t i = 0; i < def.size() && i < 8; ++i) raw |= std::uint64_t{def[i]} << (8 * i);
    if (is_signed(e.type)) {
      const unsigned shift = 64 - bit_size(e.type).value_or(64);
      return std::to_string(static_cast<std::int64_t>(raw << shift) >> shift);
    }
    char b[24];
    std::snprintf(b, sizeof b, "0x%0*llX", static_cast<int>(def.size() * 2), static_cast<unsigned long long>(raw));
    return std::string(b);
  };
  auto body = [&](const ObjectEntry& e, const std::vector<std::uint8_t>& def) {
    out << "ParameterName=" << e.name << "\nObjectType=0x7\nDataType=" << hex16(static_cast<std::uint16_t>(e.type))
        << "\nAccessType=" << to_string(e.access) << "\nDefaultValue=" << value_text(e, def)
        << "\nPDOMapping=" << (e.pdo_mappable ? 1 : 0) << "\n\n";
  };
  for (const auto& [index, entries] : by_index) {
    char name[16];
    std::snprintf(name, sizeof name, "%04X", index);
    const bool var = entries.size() == 1 && entries.front().first->sub == 0;
    if (var) {
      out << "[" << name << "]\n";
      body(*entries.front().first, entries.front().second);
      continue;
    }
    out << "[" << name << "]\nParameterName=" << entries.front().first->name
        << "\nObjectType=0x9\nSubNumber=" << entries.size() << "\n\n";
    for (const auto& [e, def] : entries) {
      char sub[8];
      std::snprintf(sub, sizeof sub, "%X", e->sub);
      out << "[" << name << "sub" << sub << "]\n";
      body(*e, def);
    }
  }
}

}  // namespace joule::canopen::slave
