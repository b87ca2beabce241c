// SPDX-License-Identifier: Apache-2.0
#pragma once
// Electronic data sheets (CiA 306): the INI file a drive's vendor ships. Read to learn a
// device's objects (type, access, PDO-mappable, default value with $NODEID expressions) and to
// check a configured PDO mapping against what the device says it can do.

#include <cstdint>
#include <istream>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "joule/canopen/cia301.hpp"
#include "joule/canopen/data_type.hpp"
#include "joule/canopen/pdo.hpp"

namespace joule::canopen {

enum class Access { kReadOnly, kWriteOnly, kReadWrite, kReadWriteRead, kReadWriteWrite, kConst };
const char* to_string(Access access) noexcept;
constexpr bool is_readable(Access a) noexcept { return a != Access::kWriteOnly; }
constexpr bool is_writable(Access a) noexcept {
  return a == Access::kWriteOnly || a == Access::kReadWrite || a == Access::kReadWriteRead ||
         a == Access::kReadWriteWrite;
}

struct EdsObject {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::string name;
  std::uint8_t object_type = 0x7;  // 0x7 VAR, 0x8 ARRAY, 0x9 RECORD
  DataType type = DataType::kUnsigned8;
  Access access = Access::kReadOnly;
  std::string default_value;  // as written, e.g. "$NODEID+0x180"
  bool pdo_mappable = false;
  bool readable() const noexcept { return is_readable(access); }
  bool writable() const noexcept { return is_writable(access); }
};

class EdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Eds {
 public:
  // Parses an EDS or DCF. Throws EdsError "<source>:<line>: <what>" for lines that are neither
  // "[section]" nor "key=value", and for object sections with a bad data or access type.
  static Eds parse(std::istream& in, const std::string& source = "EDS");
  static Eds load(const std::string& path);

  // A VAR object is found at sub-index 0; array and record entries at theirs.
  const EdsObject* find(std::uint16_t index, std::uint8_t sub) const noexcept;
  std::size_t size() const noexcept { return objects_.size(); }
  // [DeviceInfo] keys, e.g. "VendorName", "ProductName".
  std::string device_info(const std::string& key) const;

 private:
  std::map<std::uint32_t, EdsObject> objects_;
  std::map<std::string, std::string> device_info_;
};

// The value of an EDS number: decimal, 0x hex or leading-0 octal, optionally "$NODEID+" or
// "+$NODEID" (case-insensitive). Throws EdsError naming the text.
std::int64_t evaluate_eds_value(const std::string& text, NodeId node);

// Every reason a mapping does not fit the device, empty when it fits: missing objects, objects
// not PDO-mappable, not readable (TPDO) or not writable (RPDO), lengths that differ from the type.
std::vector<std::string> check_mapping(const Eds& eds, const PdoMapping& mapping, PdoDirection direction);

}  // namespace joule::canopen
