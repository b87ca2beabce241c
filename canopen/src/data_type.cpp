// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/data_type.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace joule::canopen {
namespace {

struct TypeName {
  DataType type;
  const char* name;
};
constexpr TypeName kTypeNames[] = {
    {DataType::kUnsigned8, "u8"},   {DataType::kUnsigned16, "u16"},       {DataType::kUnsigned32, "u32"},
    {DataType::kUnsigned64, "u64"}, {DataType::kInteger8, "i8"},          {DataType::kInteger16, "i16"},
    {DataType::kInteger32, "i32"},  {DataType::kInteger64, "i64"},        {DataType::kReal32, "f32"},
    {DataType::kReal64, "f64"},     {DataType::kVisibleString, "string"}, {DataType::kDomain, "domain"},
};

std::string range_of(DataType t) {
  const unsigned bits = *bit_size(t);
  if (is_signed(t)) {
    std::string range = "-";  // appended, not "-" + string&& (GCC 12's false -Wrestrict)
    range += std::to_string(std::uint64_t{1} << (bits - 1));
    range += "..";
    range += std::to_string((std::uint64_t{1} << (bits - 1)) - 1);
    return range;
  }
  return "0.." +
         std::to_string(bits == 64 ? std::numeric_limits<std::uint64_t>::max() : (std::uint64_t{1} << bits) - 1);
}

[[noreturn]] void bad(std::string_view text, DataType t, const std::string& why) {
  throw std::invalid_argument("value '" + std::string(text) + "' is not a " + type_name(t) + ": " + why);
}

}  // namespace

const char* to_string(DataType t) noexcept {
  switch (t) {
    case DataType::kBoolean: return "BOOLEAN";
    case DataType::kInteger8: return "INTEGER8";
    case DataType::kInteger16: return "INTEGER16";
    case DataType::kInteger32: return "INTEGER32";
    case DataType::kUnsigned8: return "UNSIGNED8";
    case DataType::kUnsigned16: return "UNSIGNED16";
    case DataType::kUnsigned32: return "UNSIGNED32";
    case DataType::kReal32: return "REAL32";
    case DataType::kVisibleString: return "VISIBLE_STRING";
    case DataType::kOctetString: return "OCTET_STRING";
    case DataType::kUnicodeString: return "UNICODE_STRING";
    case DataType::kTimeOfDay: return "TIME_OF_DAY";
    case DataType::kTimeDifference: return "TIME_DIFFERENCE";
    case DataType::kDomain: return "DOMAIN";
    case DataType::kInteger24: return "INTEGER24";
    case DataType::kReal64: return "REAL64";
    case DataType::kInteger64: return "INTEGER64";
    case DataType::kUnsigned24: return "UNSIGNED24";
    case DataType::kUnsigned64: return "UNSIGNED64";
  }
  return "unknown";
}

std::optional<unsigned> bit_size(DataType t) noexcept {
  switch (t) {
    case DataType::kBoolean: return 1;
    case DataType::kInteger8:
    case DataType::kUnsigned8: return 8;
    case DataType::kInteger16:
    case DataType::kUnsigned16: return 16;
    case DataType::kInteger24:
    case DataType::kUnsigned24: return 24;
    case DataType::kInteger32:
    case DataType::kUnsigned32:
    case DataType::kReal32: return 32;
    case DataType::kTimeOfDay:
    case DataType::kTimeDifference: return 48;
    case DataType::kInteger64:
    case DataType::kUnsigned64:
    case DataType::kReal64: return 64;
    default: return std::nullopt;
  }
}

bool is_signed(DataType t) noexcept {
  return t == DataType::kInteger8 || t == DataType::kInteger16 || t == DataType::kInteger24 ||
         t == DataType::kInteger32 || t == DataType::kInteger64;
}

std::optional<DataType> parse_type_name(std::string_view name) noexcept {
  for (const TypeName& t : kTypeNames) {
    if (name == t.name) return t.type;
  }
  return std::nullopt;
}

const char* type_name(DataType type) noexcept {
  for (const TypeName& t : kTypeNames) {
    if (t.type == type) return t.name;
  }
  return to_string(type);
}

std::vector<std::uint8_t> encode_value(DataType type, std::string_view text) {
  if (type == DataType::kVisibleString || type == DataType::kOctetString) return {text.begin(), text.end()};
  if (type == DataType::kDomain) throw std::invalid_argument("a domain is written from a file, not as text");
  const auto bits = bit_size(type);
  if (!bits || *bits % 8 != 0) throw std::invalid_argument(std::string("cannot encode a ") + to_string(type));
  const std::size_t n = *bits / 8;
  std::uint64_t raw = 0;
  if (type == DataType::kReal32 || type == DataType::kReal64) {
    std::string s(text);
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != '\0' || !std::isfinite(v)) bad(text, type, "expected a finite number");
    if (type == DataType::kReal32) {
      const auto f = static_cast<float>(v);
      std::uint32_t u = 0;
      std::memcpy(&u, &f, 4);
      raw = u;
    } else {
      std::memcpy(&raw, &v, 8);
    }
  } else {
    std::string_view t = text;
    const bool negative = !t.empty() && t.front() == '-';
    if (negative) t.remove_prefix(1);
    int base = 10;
    if (t.size() > 2 && t[0] == '0' && (t[1] == 'x' || t[1] == 'X')) {
      base = 16;
      t.remove_prefix(2);
    }
    std::uint64_t magnitude = 0;
    const auto r = std::from_chars(t.data(), t.data() + t.size(), magnitude, base);
    if (t.empty() || r.ec != std::errc{} || r.ptr != t.data() + t.size())
      bad(text, type, "expected an integer, range " + range_of(type));
    if (is_signed(type)) {
      const std::uint64_t limit = std::uint64_t{1} << (*bits - 1);
      if (negative ? magnitude > limit : magnitude >= limit) bad(text, type, "out of range " + range_of(type));
      raw = negative ? ~magnitude + 1 : magnitude;
    } else {
      if (negative || (*bits < 64 && magnitude >= (std::uint64_t{1} << *bits)))
        bad(text, type, "out of range " + range_of(type));
      raw = magnitude;
    }
  }
  std::vector<std::uint8_t> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<std::uint8_t>(raw >> (8 * i));
  return out;
}

std::string format_value(DataType type, std::span<const std::uint8_t> bytes) {
  if (type == DataType::kVisibleString) return {bytes.begin(), bytes.end()};
  const auto bits = bit_size(type);
  if (!bits || type == DataType::kDomain || type == DataType::kOctetString || *bits % 8 != 0) {
    std::string hex;
    char b[4];
    for (std::uint8_t x : bytes) {
      std::snprintf(b, sizeof b, "%02X", x);
      if (!hex.empty()) hex += ' ';
      hex += b;
    }
    return hex;
  }
  if (bytes.size() != *bits / 8) {
    throw std::invalid_argument(std::string("a ") + type_name(type) + " has " + std::to_string(*bits / 8) +
                                " bytes, got " + std::to_string(bytes.size()));
  }
  std::uint64_t raw = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i) raw |= std::uint64_t{bytes[i]} << (8 * i);
  char b[64];
  if (type == DataType::kReal32) {
    float f = 0;
    const auto u = static_cast<std::uint32_t>(raw);
    std::memcpy(&f, &u, 4);
    std::snprintf(b, sizeof b, "%.9g", static_cast<double>(f));
  } else if (type == DataType::kReal64) {
    double d = 0;
    std::memcpy(&d, &raw, 8);
    std::snprintf(b, sizeof b, "%.17g", d);
  } else if (is_signed(type)) {
    const unsigned shift = 64 - *bits;
    const auto v = static_cast<std::int64_t>(raw << shift) >> shift;
    std::snprintf(b, sizeof b, "%lld", static_cast<long long>(v));
  } else {
    std::snprintf(b, sizeof b, "%llu (0x%0*llX)", static_cast<unsigned long long>(raw),
                  static_cast<int>(bytes.size() * 2), static_cast<unsigned long long>(raw));
  }
  return b;
}

}  // namespace joule::canopen
