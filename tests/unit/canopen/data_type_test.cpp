// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/data_type.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace joule::canopen {
namespace {

using ::testing::HasSubstr;
using Bytes = std::vector<std::uint8_t>;

TEST(DataType, integers_encode_little_endian_within_their_range) {
  EXPECT_EQ(encode_value(DataType::kUnsigned16, "1000"), (Bytes{0xE8, 0x03}));
  EXPECT_EQ(encode_value(DataType::kUnsigned32, "0x00020192"), (Bytes{0x92, 0x01, 0x02, 0x00}));
  EXPECT_EQ(encode_value(DataType::kInteger8, "-128"), (Bytes{0x80}));
  EXPECT_EQ(encode_value(DataType::kInteger32, "-1000"), (Bytes{0x18, 0xFC, 0xFF, 0xFF}));
  EXPECT_EQ(encode_value(DataType::kUnsigned64, "18446744073709551615"), Bytes(8, 0xFF));
  EXPECT_EQ(encode_value(DataType::kInteger64, "-9223372036854775808"), (Bytes{0, 0, 0, 0, 0, 0, 0, 0x80}));
  EXPECT_EQ(encode_value(DataType::kReal32, "1.5"), (Bytes{0x00, 0x00, 0xC0, 0x3F}));
  EXPECT_EQ(encode_value(DataType::kVisibleString, "joule"), (Bytes{'j', 'o', 'u', 'l', 'e'}));
}

TEST(DataType, values_out_of_range_name_the_range) {
  try {
    encode_value(DataType::kUnsigned8, "256");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("value '256' is not a u8: out of range 0..255"));
  }
  EXPECT_THROW(encode_value(DataType::kInteger8, "128"), std::invalid_argument);
  EXPECT_THROW(encode_value(DataType::kUnsigned16, "-1"), std::invalid_argument);
  EXPECT_THROW(encode_value(DataType::kUnsigned16, "12x"), std::invalid_argument);
  EXPECT_THROW(encode_value(DataType::kReal64, "nan"), std::invalid_argument);
  EXPECT_THROW(encode_value(DataType::kDomain, "x"), std::invalid_argument);
}

TEST(DataType, values_format_back) {
  EXPECT_EQ(format_value(DataType::kUnsigned32, Bytes{0x92, 0x01, 0x02, 0x00}), "131474 (0x00020192)");
  EXPECT_EQ(format_value(DataType::kInteger16, Bytes{0x18, 0xFC}), "-1000");
  EXPECT_EQ(format_value(DataType::kReal64, encode_value(DataType::kReal64, "0.1")), "0.10000000000000001");
  EXPECT_EQ(format_value(DataType::kDomain, Bytes{0xDE, 0xAD}), "DE AD");
  EXPECT_EQ(format_value(DataType::kVisibleString, Bytes{'h', 'i'}), "hi");
  EXPECT_THROW(format_value(DataType::kUnsigned32, Bytes{1, 2}), std::invalid_argument);
  for (const char* name : {"u8", "u16", "u32", "u64", "i8", "i16", "i32", "i64", "f32", "f64", "string", "domain"}) {
    const auto t = parse_type_name(name);
    ASSERT_TRUE(t) << name;
    EXPECT_STREQ(type_name(*t), name);
  }
  EXPECT_FALSE(parse_type_name("u128"));
}

}  // namespace
}  // namespace joule::canopen
