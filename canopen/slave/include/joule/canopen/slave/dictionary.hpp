// SPDX-License-Identifier: Apache-2.0
#pragma once
// A node's object dictionary: typed entries with access rights, PDO-mappable flags, value
// ranges, power-on defaults and optional hooks for side effects. The SDO server reads and writes
// it with the CiA 301 abort codes; the application (joule-vdrive) uses the raw accessors.

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <ostream>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "joule/canopen/data_type.hpp"
#include "joule/canopen/eds.hpp"
#include "joule/canopen/slave/sdo_server.hpp"

namespace joule::canopen::slave {

struct ObjectEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::string name;
  DataType type = DataType::kUnsigned8;
  Access access = Access::kReadOnly;
  bool pdo_mappable = false;
  std::vector<std::uint8_t> value;       // little-endian, as on the bus
  std::optional<std::int64_t> min, max;  // for integer types
  // Called after a checked SDO write stored the value; an error is returned to the client as
  // its abort and the old value is restored.
  std::function<std::error_code(const ObjectEntry&)> on_write;
  // Called before an SDO read or a TPDO samples the value, to refresh it.
  std::function<void(ObjectEntry&)> on_read;
};

class Dictionary final : public ObjectDictionary {
 public:
  // Adds an entry; its value is also its power-on default. Throws std::invalid_argument for a
  // duplicate or a value whose length does not match the type.
  ObjectEntry& add(ObjectEntry entry);
  // Convenience for integer entries: the value from an integer.
  ObjectEntry& add(std::uint16_t index, std::uint8_t sub, std::string name, DataType type, Access access,
                   std::int64_t value, bool pdo_mappable = false);

  // SDO access with the standard's checks: existence, access, length, range.
  std::error_code read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out) override;
  std::error_code write(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data) override;

  // The application's access: no access checks, no hooks.
  ObjectEntry* find(std::uint16_t index, std::uint8_t sub) noexcept;
  const ObjectEntry* find(std::uint16_t index, std::uint8_t sub) const noexcept;
  bool has_index(std::uint16_t index) const noexcept;
  std::int64_t get_int(std::uint16_t index, std::uint8_t sub) const noexcept;  // 0 when absent
  bool set_int(std::uint16_t index, std::uint8_t sub, std::int64_t value) noexcept;

  // Restores the power-on values of the entries in [first, last] (reset node: all; reset
  // communication: 0x1000-0x1FFF).
  void reset(std::uint16_t first = 0x0000, std::uint16_t last = 0xFFFF);

  // The entry's value as it stands is its power-on value from now on (a model taking its
  // defaults from an EDS); false when absent.
  bool make_default(std::uint16_t index, std::uint8_t sub) noexcept {
    const auto it = entries_.find(std::uint32_t{index} << 8 | sub);
    if (it == entries_.end()) return false;
    it->second.default_value = it->second.entry.value;
    return true;
  }
  // Takes every sub-index of `index` out (a drive model that lacks an object); false when absent.
  bool remove(std::uint16_t index) noexcept {
    const auto first = entries_.lower_bound(std::uint32_t{index} << 8);
    const auto last = entries_.lower_bound((std::uint32_t{index} + 1) << 8);
    const bool any = first != last;
    entries_.erase(first, last);
    return any;
  }

  std::size_t size() const noexcept { return entries_.size(); }
  // Every entry in index/sub-index order, with its power-on value.
  template <typename F>
  void for_each(F&& f) const {
    for (const auto& [k, stored] : entries_) f(stored.entry, stored.default_value);
  }

 private:
  struct Stored {
    ObjectEntry entry;
    std::vector<std::uint8_t> default_value;
  };
  std::map<std::uint32_t, Stored> entries_;
};

}  // namespace joule::canopen::slave

namespace joule::canopen::slave {

// The dictionary as an EDS (CiA 306) that Eds::parse reads back: [DeviceInfo], the object lists,
// and a section per object with its type, access, default value and PDO mapping flag.
void write_eds(std::ostream& out, const Dictionary& dictionary, const std::string& product, const std::string& vendor);

}  // namespace joule::canopen::slave
