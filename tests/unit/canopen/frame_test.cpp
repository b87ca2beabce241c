// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/frame.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>

namespace joule::canopen {
namespace {

using ::testing::HasSubstr;

template <typename Fn>
std::string error_of(Fn&& fn) {
  try {
    fn();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Frame, standard_data_frame_keeps_identifier_and_payload) {
  const std::array<std::uint8_t, 4> bytes{0xDE, 0xAD, 0xBE, 0xEF};
  const Frame f = Frame::data(0x123, bytes);
  EXPECT_EQ(f.id(), 0x123U);
  EXPECT_FALSE(f.extended());
  EXPECT_EQ(f.kind(), FrameKind::kData);
  EXPECT_EQ(f.dlc(), 4);
  EXPECT_THAT(f.payload(), ::testing::ElementsAre(0xDE, 0xAD, 0xBE, 0xEF));
}

TEST(Frame, standard_identifier_above_7ff_is_rejected_with_its_range) {
  const auto msg = error_of([] { Frame::data(0x800, {}); });
  EXPECT_THAT(msg, HasSubstr("0x800"));
  EXPECT_THAT(msg, HasSubstr("0x0-0x7FF"));
}

TEST(Frame, extended_identifier_above_29_bits_is_rejected_with_its_range) {
  const auto msg = error_of([] { Frame::data(0x2000'0000, {}, IdFormat::kExtended); });
  EXPECT_THAT(msg, HasSubstr("0x20000000"));
  EXPECT_THAT(msg, HasSubstr("0x1FFFFFFF"));
  EXPECT_NO_THROW(Frame::data(kMaxExtendedId, {}, IdFormat::kExtended));
}

TEST(Frame, more_than_eight_bytes_is_rejected_naming_the_dlc) {
  const std::array<std::uint8_t, 9> nine{};
  const auto msg = error_of([&] { Frame::data(0x1, nine); });
  EXPECT_THAT(msg, HasSubstr("DLC 9"));
  EXPECT_THAT(msg, HasSubstr("0-8"));
  EXPECT_THAT(error_of([] { Frame::remote(0x1, 9); }), HasSubstr("DLC 9"));
}

TEST(Frame, noexcept_factories_report_errors_by_code) {
  std::error_code ec;
  const std::array<std::uint8_t, 9> nine{};
  const Frame bad = Frame::data(0x1, nine, IdFormat::kStandard, ec);
  EXPECT_EQ(ec, FrameErrc::kDlcOutOfRange);
  EXPECT_EQ(bad, Frame{});
  Frame::remote(0x800, 0, IdFormat::kStandard, ec);
  EXPECT_EQ(ec, FrameErrc::kIdOutOfRange);
  EXPECT_THAT(ec.message(), HasSubstr("identifier"));
  Frame::data(0x7FF, {}, IdFormat::kStandard, ec);
  EXPECT_FALSE(ec);
}

TEST(Frame, remote_frame_has_a_dlc_but_no_payload) {
  const Frame f = Frame::remote(0x701, 1);
  EXPECT_TRUE(f.is_remote());
  EXPECT_EQ(f.dlc(), 1);
  EXPECT_TRUE(f.payload().empty());
}

TEST(Frame, error_frame_carries_class_and_eight_bytes) {
  const std::array<std::uint8_t, 8> d{0, 0x10, 0, 0, 0, 0, 0x80, 0};
  const Frame f = Frame::error(0x04, d);
  EXPECT_TRUE(f.is_error());
  EXPECT_EQ(f.dlc(), 8);
  EXPECT_EQ(f[1], 0x10);
  EXPECT_THAT(error_of([&] { Frame::error(0x2000'0000, d); }), HasSubstr("29-bit"));
}

TEST(Frame, equal_frames_compare_equal_and_differ_by_format) {
  const std::array<std::uint8_t, 1> b{7};
  EXPECT_EQ(Frame::data(0x10, b), Frame::data(0x10, b));
  EXPECT_NE(Frame::data(0x10, b), Frame::data(0x10, b, IdFormat::kExtended));
  EXPECT_NE(Frame::data(0x10, {}), Frame::remote(0x10, 0));
}

TEST(Frame, to_string_is_readable) {
  const std::array<std::uint8_t, 2> b{0xAB, 0x01};
  EXPECT_EQ(to_string(Frame::data(0x123, b)), "123 [2] AB 01");
  EXPECT_EQ(to_string(Frame::remote(0x1234, 3, IdFormat::kExtended)), "00001234 remote [3]");
}

}  // namespace
}  // namespace joule::canopen
