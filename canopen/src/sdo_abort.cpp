// SPDX-License-Identifier: Apache-2.0
#include "joule/canopen/sdo_abort.hpp"
#include "joule/canopen/hex.hpp"

#include <cstdio>

namespace joule::canopen {
namespace {

class SdoCategory final : public std::error_category {
 public:
  const char* name() const noexcept override { return "canopen.sdo"; }
  std::string message(int value) const override {
    return to_string(static_cast<SdoAbort>(static_cast<std::uint32_t>(value)));
  }
};

}  // namespace

const char* description(SdoAbort code) noexcept {
  switch (code) {
    case SdoAbort::kToggleBitNotAlternated: return "Toggle bit not alternated";
    case SdoAbort::kProtocolTimedOut: return "SDO protocol timed out";
    case SdoAbort::kInvalidCommandSpecifier: return "Client/server command specifier not valid or unknown";
    case SdoAbort::kInvalidBlockSize: return "Invalid block size (block mode only)";
    case SdoAbort::kInvalidSequenceNumber: return "Invalid sequence number (block mode only)";
    case SdoAbort::kCrcError: return "CRC error (block mode only)";
    case SdoAbort::kOutOfMemory: return "Out of memory";
    case SdoAbort::kUnsupportedAccess: return "Unsupported access to an object";
    case SdoAbort::kReadOfWriteOnly: return "Attempt to read a write only object";
    case SdoAbort::kWriteOfReadOnly: return "Attempt to write a read only object";
    case SdoAbort::kObjectDoesNotExist: return "Object does not exist in the object dictionary";
    case SdoAbort::kObjectNotMappable: return "Object cannot be mapped to the PDO";
    case SdoAbort::kPdoLengthExceeded:
      return "The number and length of the objects to be mapped would exceed PDO length";
    case SdoAbort::kParameterIncompatibility: return "General parameter incompatibility reason";
    case SdoAbort::kInternalIncompatibility: return "General internal incompatibility in the device";
    case SdoAbort::kHardwareError: return "Access failed due to a hardware error";
    case SdoAbort::kLengthMismatch: return "Data type does not match, length of service parameter does not match";
    case SdoAbort::kLengthTooHigh: return "Data type does not match, length of service parameter too high";
    case SdoAbort::kLengthTooLow: return "Data type does not match, length of service parameter too low";
    case SdoAbort::kSubIndexDoesNotExist: return "Sub-index does not exist";
    case SdoAbort::kInvalidValue: return "Invalid value for parameter (download only)";
    case SdoAbort::kValueTooHigh: return "Value of parameter written too high (download only)";
    case SdoAbort::kValueTooLow: return "Value of parameter written too low (download only)";
    case SdoAbort::kMaxBelowMin: return "Maximum value is less than minimum value";
    case SdoAbort::kResourceNotAvailable: return "Resource not available: SDO connection";
    case SdoAbort::kGeneralError: return "General error";
    case SdoAbort::kDataNotTransferred: return "Data cannot be transferred or stored to the application";
    case SdoAbort::kDataNotTransferredLocalControl:
      return "Data cannot be transferred or stored to the application because of local control";
    case SdoAbort::kDataNotTransferredDeviceState:
      return "Data cannot be transferred or stored to the application because of the present device state";
    case SdoAbort::kNoObjectDictionary:
      return "Object dictionary dynamic generation fails or no object dictionary is present";
    case SdoAbort::kNoDataAvailable: return "No data available";
  }
  return "Unknown SDO abort code";
}

const std::error_category& sdo_category() noexcept {
  static const SdoCategory category;
  return category;
}

std::error_code make_error_code(SdoAbort code) noexcept {
  return {static_cast<int>(static_cast<std::uint32_t>(code)), sdo_category()};
}

std::string to_string(SdoAbort code) {
  return "SDO abort " + hex32(static_cast<std::uint32_t>(code)) + ": " + std::string(description(code));
}

}  // namespace joule::canopen
