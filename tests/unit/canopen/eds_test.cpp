// SPDX-License-Identifier: Apache-2.0
// The EDS reader on a CiA 402 drive-style EDS (tests/data/cia402_drive.eds), $NODEID
// expressions, errors with their line, and mapping checks.
#include "joule/canopen/eds.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sstream>

namespace joule::canopen {
namespace {

using ::testing::HasSubstr;

const Eds& drive() {
  static const Eds eds = Eds::load(JOULE_TEST_DATA "/cia402_drive.eds");
  return eds;
}

TEST(Eds, reads_objects_with_type_access_and_mapping_flags) {
  const EdsObject* sw = drive().find(0x6041, 0);
  ASSERT_NE(sw, nullptr);
  EXPECT_EQ(sw->name, "Statusword");
  EXPECT_EQ(sw->type, DataType::kUnsigned16);
  EXPECT_EQ(sw->access, Access::kReadOnly);
  EXPECT_TRUE(sw->pdo_mappable);
  EXPECT_FALSE(sw->writable());
  EXPECT_EQ(drive().find(0x6040, 0)->access, Access::kReadWriteWrite);
  EXPECT_EQ(drive().find(0x6060, 0)->type, DataType::kInteger8);
  EXPECT_EQ(drive().find(0x1018, 2)->name, "Product code");
  EXPECT_EQ(evaluate_eds_value(drive().find(0x1018, 2)->default_value, 1), 0x402);
  EXPECT_EQ(drive().find(0x1018, 0)->type, DataType::kUnsigned8);  // the record's sub 0, not its header
  EXPECT_EQ(drive().find(0x60C2, 2)->type, DataType::kInteger8);
  EXPECT_EQ(drive().find(0x1008, 0)->type, DataType::kVisibleString);
  EXPECT_EQ(drive().find(0x2000, 0), nullptr);
  EXPECT_EQ(drive().device_info("ProductName"), "CiA 402 test drive");
  EXPECT_EQ(drive().find(0x6502, 0)->default_value, "0x00000385");
}

TEST(Eds, nodeid_expressions_and_numbers) {
  EXPECT_EQ(evaluate_eds_value(drive().find(0x1400, 1)->default_value, 2), 0x202);
  EXPECT_EQ(evaluate_eds_value(drive().find(0x1800, 1)->default_value, 5), 0x185);
  EXPECT_EQ(evaluate_eds_value("$NODEID", 9), 9);
  EXPECT_EQ(evaluate_eds_value("$nodeid+0x80", 3), 0x83);
  EXPECT_EQ(evaluate_eds_value("-3", 1), -3);
  EXPECT_EQ(evaluate_eds_value("010", 1), 8);
  EXPECT_THROW(evaluate_eds_value("0xZZ", 1), EdsError);
  EXPECT_THROW(evaluate_eds_value("", 1), EdsError);
}

TEST(Eds, a_malformed_file_is_refused_with_its_line) {
  std::istringstream bad("[1000]\nParameterName=Device type\nDataType 0x0007\n");
  try {
    Eds::parse(bad, "drive.eds");
    FAIL();
  } catch (const EdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("drive.eds:3: expected key=value"));
  }
  std::istringstream bad_type("[1000]\nDataType=0x0042\n");
  EXPECT_THROW(Eds::parse(bad_type), EdsError);
  std::istringstream bad_access("[1000]\nAccessType=rx\n");
  try {
    Eds::parse(bad_access, "x.eds");
    FAIL();
  } catch (const EdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("x.eds:2: AccessType 'rx'"));
  }
  EXPECT_THROW(Eds::load("/nonexistent/drive.eds"), EdsError);
}

TEST(Eds, a_csp_mapping_fits_the_drive) {
  EXPECT_THAT(check_mapping(drive(), PdoMapping::of({{0x6040, 0, 16}, {0x607A, 0, 32}}), PdoDirection::kReceive),
              ::testing::IsEmpty());
  EXPECT_THAT(check_mapping(drive(), PdoMapping::of({{0x6041, 0, 16}, {0x6064, 0, 32}, {0x6078, 0, 16}}),
                            PdoDirection::kTransmit),
              ::testing::IsEmpty());
}

TEST(Eds, mapping_problems_are_named) {
  const auto p =
      check_mapping(drive(), PdoMapping::of({{0x6041, 0, 16}, {0x6064, 0, 16}, {0x2000, 0, 8}, {0x6060, 0, 8}}),
                    PdoDirection::kReceive);
  EXPECT_EQ(p, (std::vector<std::string>{
                   "0x6041:00 (Statusword) is ro: an RPDO needs a writable object",
                   "0x6064:00 (Position actual value) is ro: an RPDO needs a writable object",
                   "0x6064:00 (Position actual value) is INTEGER32 (32 bits), mapped with 16",
                   "0x2000:00 does not exist in the EDS",
                   "0x6060:00 (Modes of operation) is not PDO-mappable",
               }));
}

}  // namespace
}  // namespace joule::canopen
