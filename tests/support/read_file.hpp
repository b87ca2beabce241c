// SPDX-License-Identifier: Apache-2.0
#pragma once
// A file's whole text, for the tests that read what jouled wrote (its log, moves.jsonl, a
// client's output); empty when it cannot be read.

#include <fstream>
#include <sstream>
#include <string>

namespace joule::testing {

inline std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace joule::testing
