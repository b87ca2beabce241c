// SPDX-License-Identifier: Apache-2.0
#pragma once
// SDO abort codes (CiA 301, 7.2.4.3.17) as an error_code enum with the standard's names.

#include <cstdint>
#include <string>
#include <system_error>

namespace joule::canopen {

enum class SdoAbort : std::uint32_t {
  kToggleBitNotAlternated = 0x0503'0000,
  kProtocolTimedOut = 0x0504'0000,
  kInvalidCommandSpecifier = 0x0504'0001,
  kInvalidBlockSize = 0x0504'0002,
  kInvalidSequenceNumber = 0x0504'0003,
  kCrcError = 0x0504'0004,
  kOutOfMemory = 0x0504'0005,
  kUnsupportedAccess = 0x0601'0000,
  kReadOfWriteOnly = 0x0601'0001,
  kWriteOfReadOnly = 0x0601'0002,
  kObjectDoesNotExist = 0x0602'0000,
  kObjectNotMappable = 0x0604'0041,
  kPdoLengthExceeded = 0x0604'0042,
  kParameterIncompatibility = 0x0604'0043,
  kInternalIncompatibility = 0x0604'0047,
  kHardwareError = 0x0606'0000,
  kLengthMismatch = 0x0607'0010,
  kLengthTooHigh = 0x0607'0012,
  kLengthTooLow = 0x0607'0013,
  kSubIndexDoesNotExist = 0x0609'0011,
  kInvalidValue = 0x0609'0030,
  kValueTooHigh = 0x0609'0031,
  kValueTooLow = 0x0609'0032,
  kMaxBelowMin = 0x0609'0036,
  kResourceNotAvailable = 0x060A'0023,
  kGeneralError = 0x0800'0000,
  kDataNotTransferred = 0x0800'0020,
  kDataNotTransferredLocalControl = 0x0800'0021,
  kDataNotTransferredDeviceState = 0x0800'0022,
  kNoObjectDictionary = 0x0800'0023,
  kNoDataAvailable = 0x0800'0024,
};

// The standard's description, e.g. "Object does not exist in the object dictionary"; codes the
// standard does not define read "Unknown SDO abort code".
const char* description(SdoAbort code) noexcept;

const std::error_category& sdo_category() noexcept;
std::error_code make_error_code(SdoAbort code) noexcept;

// "SDO abort 0x06020000: Object does not exist in the object dictionary"
std::string to_string(SdoAbort code);

}  // namespace joule::canopen

template <>
struct std::is_error_code_enum<joule::canopen::SdoAbort> : std::true_type {};
