// SPDX-License-Identifier: Apache-2.0
#pragma once
// joulectl's direct mode: commissioning and debugging on the bus itself, without the daemon.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/sdo_client.hpp"

namespace joule::joulectl {

struct DirectOptions {
  std::string iface;  // empty: daemon mode
  canopen::SdoConfig sdo{};
  canopen::SdoMode mode = canopen::SdoMode::kAuto;
};

// Each returns the process exit status: 0 done, 1 the node refused or did not answer.
int nmt(canopen::Bus& bus, const std::string& command, const std::string& node);
int sdo_read(canopen::Bus& bus, const DirectOptions& o, unsigned node, std::uint16_t index, std::uint8_t sub,
             const std::string& type, const std::string& file);
int sdo_write(canopen::Bus& bus, const DirectOptions& o, unsigned node, std::uint16_t index, std::uint8_t sub,
              const std::string& type, const std::string& value);
int scan(canopen::Bus& bus, const DirectOptions& o, std::chrono::milliseconds timeout);
int watch(canopen::Bus& bus, std::optional<std::uint64_t> count, std::optional<double> seconds);

}  // namespace joule::joulectl
