// SPDX-License-Identifier: Apache-2.0
#pragma once
// Strict YAML for joule's configuration files (jouled's joule.yaml, joule-vdrive's drives file):
// every key known, every value checked, every error a ConfigError naming file:line:column, the
// key and what was expected.

#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <set>
#include <string>

#include "joule/config/error.hpp"

namespace joule::config {

class StrictYaml {
 public:
  explicit StrictYaml(std::string source) : source_(std::move(source)) {}

  // The document; a syntax error becomes a ConfigError at its line and column.
  YAML::Node parse(const std::string& text) const;
  // The text of a file; a ConfigError when it cannot be read.
  static std::string read_file(const std::string& path);

  [[noreturn]] void fail(const YAML::Node& n, const std::string& what) const;
  // Throws for a key that is not in `allowed`, naming it and what was expected.
  void keys(const YAML::Node& map, const std::string& where, const std::set<std::string>& allowed) const;
  double number(const YAML::Node& n, const std::string& key, double lo, double hi) const;
  double above(const YAML::Node& n, const std::string& key, double min) const;     // > min
  double at_least(const YAML::Node& n, const std::string& key, double min) const;  // >= min
  long integer(const YAML::Node& n, const std::string& key, long lo, long hi) const;
  // A 32-bit value as CANopen writes them: decimal or 0x hex.
  std::uint32_t u32(const YAML::Node& n, const std::string& key) const;
  std::string text(const YAML::Node& n, const std::string& key) const;
  bool boolean(const YAML::Node& n, const std::string& key) const;

  static std::string scalar(const YAML::Node& n);
  const std::string& source() const noexcept { return source_; }

 private:
  double any_number(const YAML::Node& n, const std::string& key) const;
  std::string source_;
};

}  // namespace joule::config
