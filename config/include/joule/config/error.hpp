// SPDX-License-Identifier: Apache-2.0
#pragma once
// What a configuration file that cannot be used throws: the message names file:line:column, the
// key and what was expected.

#include <stdexcept>

namespace joule::config {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace joule::config
