// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/eds.hpp"
#include "joule/canopen/hex.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>

namespace joule::canopen {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool parse_unsigned(const std::string& text, std::uint64_t& out) {
  if (text.empty()) return false;
  int base = 10;
  std::size_t at = 0;
  if (text.size() > 2 && text[0] == '0' && (text[1] == 'x' || text[1] == 'X')) {
    base = 16;
    at = 2;
  } else if (text.size() > 1 && text[0] == '0') {
    base = 8;
    at = 1;
  }
  std::uint64_t v = 0;
  for (; at < text.size(); ++at) {
    const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(text[at])));
    int d = -1;
    if (c >= '0' && c <= '9') d = c - '0';
    if (c >= 'a' && c <= 'f') d = c - 'a' + 10;
    if (d < 0 || d >= base) return false;
    v = v * static_cast<std::uint64_t>(base) + static_cast<std::uint64_t>(d);
  }
  out = v;
  return true;
}

// "1018", "1018sub1", "1018SUB0A": the object section names.
bool parse_object_section(const std::string& name, std::uint16_t& index, std::optional<std::uint8_t>& sub) {
  const std::string l = lower(name);
  const auto pos = l.find("sub");
  const std::string idx = l.substr(0, pos);
  std::uint64_t v = 0;
  if (idx.size() != 4 || !parse_unsigned("0x" + idx, v)) return false;
  index = static_cast<std::uint16_t>(v);
  sub.reset();
  if (pos != std::string::npos) {
    std::uint64_t s = 0;
    if (!parse_unsigned("0x" + l.substr(pos + 3), s) || s > 0xFF) return false;
    sub = static_cast<std::uint8_t>(s);
  }
  return true;
}

std::optional<Access> parse_access(const std::string& text) {
  const std::string l = lower(text);
  if (l == "ro") return Access::kReadOnly;
  if (l == "wo") return Access::kWriteOnly;
  if (l == "rw") return Access::kReadWrite;
  if (l == "rwr") return Access::kReadWriteRead;
  if (l == "rww") return Access::kReadWriteWrite;
  if (l == "const") return Access::kConst;
  return std::nullopt;
}

std::string object_name(std::uint16_t index, std::uint8_t sub) { return object_address(index, sub); }

}  // namespace

const char* to_string(Access a) noexcept {
  switch (a) {
    case Access::kReadOnly: return "ro";
    case Access::kWriteOnly: return "wo";
    case Access::kReadWrite: return "rw";
    case Access::kReadWriteRead: return "rwr";
    case Access::kReadWriteWrite: return "rww";
    case Access::kConst: return "const";
  }
  return "unknown";
}

std::int64_t evaluate_eds_value(const std::string& text, NodeId node) {
  std::string t = trim(text);
  std::string l = lower(t);
  std::int64_t add = 0;
  for (const std::string& form : {std::string("$nodeid+"), std::string("+$nodeid")}) {
    if (const auto p = l.find(form); p != std::string::npos) {
      add = node;
      t.erase(p, form.size());
      l.erase(p, form.size());
    }
  }
  if (l == "$nodeid") return node;
  bool negative = false;
  if (!t.empty() && t[0] == '-') {
    negative = true;
    t.erase(0, 1);
  }
  std::uint64_t v = 0;
  if (!parse_unsigned(t, v)) throw EdsError("'" + text + "' is not a number (decimal, 0x hex, or with $NODEID)");
  const auto magnitude = static_cast<std::int64_t>(v);
  return (negative ? -magnitude : magnitude) + add;
}

Eds Eds::parse(std::istream& in, const std::string& source) {
  Eds eds;
  std::string line, section;
  std::size_t number = 0;
  EdsObject* current = nullptr;
  // "[1018]" heads an object; for a VAR it is the value (sub-index 0), for an array or record
  // only its "[1018subN]" sections are.
  std::map<std::uint16_t, EdsObject> headers;
  auto fail = [&](const std::string& what) { throw EdsError(source + ":" + std::to_string(number) + ": " + what); };
  while (std::getline(in, line)) {
    ++number;
    std::string t = trim(line);
    if (t.empty() || t[0] == ';' || t[0] == '#') continue;
    if (t.front() == '[') {
      if (t.back() != ']') fail("section header '" + t + "' has no closing ']'");
      section = trim(t.substr(1, t.size() - 2));
      std::uint16_t index = 0;
      std::optional<std::uint8_t> sub;
      current = nullptr;
      if (parse_object_section(section, index, sub)) {
        EdsObject o;
        o.index = index;
        o.sub = sub.value_or(0);
        current = sub ? &(eds.objects_[std::uint32_t{index} << 8 | *sub] = o) : &(headers[index] = o);
      }
      continue;
    }
    const auto eq = t.find('=');
    if (eq == std::string::npos) fail("expected key=value or [section], got '" + t + "'");
    const std::string key = lower(trim(t.substr(0, eq)));
    const std::string value = trim(t.substr(eq + 1));
    if (lower(section) == "deviceinfo") {
      eds.device_info_[trim(t.substr(0, eq))] = value;
      continue;
    }
    if (!current) continue;
    std::uint64_t v = 0;
    if (key == "parametername") {
      current->name = value;
    } else if (key == "objecttype") {
      if (!parse_unsigned(value, v) || v > 0xFF) fail("ObjectType '" + value + "' is not a number");
      current->object_type = static_cast<std::uint8_t>(v);
    } else if (key == "datatype") {
      const bool numeric = parse_unsigned(value, v);
      const bool variable_size = v == 0x9 || v == 0xA || v == 0xB || v == 0xF;  // strings and domains
      if (!numeric || !(bit_size(static_cast<DataType>(v)) || variable_size)) {
        fail("DataType '" + value + "' is not a CiA 301 data type");
      }
      current->type = static_cast<DataType>(v);
    } else if (key == "accesstype") {
      const auto a = parse_access(value);
      if (!a) fail("AccessType '" + value + "' is not one of ro, wo, rw, rwr, rww, const");
      current->access = *a;
    } else if (key == "defaultvalue") {
      current->default_value = value;
    } else if (key == "pdomapping") {
      current->pdo_mappable = value == "1";
    }
  }
  for (const auto& [index, header] : headers) {
    if (header.object_type != 0x8 && header.object_type != 0x9) eds.objects_.emplace(std::uint32_t{index} << 8, header);
  }
  return eds;
}

Eds Eds::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw EdsError("cannot open EDS file '" + path + "'");
  return parse(in, path);
}

const EdsObject* Eds::find(std::uint16_t index, std::uint8_t sub) const noexcept {
  const auto it = objects_.find(std::uint32_t{index} << 8 | sub);
  return it == objects_.end() ? nullptr : &it->second;
}

std::string Eds::device_info(const std::string& key) const {
  const auto it = device_info_.find(key);
  return it == device_info_.end() ? std::string() : it->second;
}

std::vector<std::string> check_mapping(const Eds& eds, const PdoMapping& mapping, PdoDirection direction) {
  std::vector<std::string> problems;
  for (const MappedObject& m : mapping.entries()) {
    const std::string name = object_name(m.index, m.sub);
    const EdsObject* o = eds.find(m.index, m.sub);
    if (!o) {
      problems.push_back(name + " does not exist in the EDS");
      continue;
    }
    const std::string label = name + " (" + o->name + ")";
    if (!o->pdo_mappable) problems.push_back(label + " is not PDO-mappable");
    if (direction == PdoDirection::kReceive && !o->writable()) {
      problems.push_back(label + " is " + to_string(o->access) + ": an RPDO needs a writable object");
    }
    if (direction == PdoDirection::kTransmit && !o->readable()) {
      problems.push_back(label + " is write-only: a TPDO needs a readable object");
    }
    if (const auto bits = bit_size(o->type); bits && *bits != m.bits) {
      problems.push_back(label + " is " + to_string(o->type) + " (" + std::to_string(*bits) + " bits), mapped with " +
                         std::to_string(m.bits));
    }
  }
  return problems;
}

}  // namespace joule::canopen
