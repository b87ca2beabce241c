// SPDX-License-Identifier: Apache-2.0
#pragma once
// A drive that offers less than its EDS: a copy of the EDS at `from` without the sections whose
// header starts with any of `indices` ("1402" takes [1402] and every [1402subN]), written to `to`.
#include <fstream>
#include <initializer_list>
#include <string>

namespace joule::testing {

inline std::string eds_without(const std::string& from, const std::string& to,
                               std::initializer_list<std::string> indices) {
  std::ifstream in(from);
  std::ofstream out(to);
  bool skip = false;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] == '[') {
      skip = false;
      for (const std::string& index : indices) skip = skip || line.rfind("[" + index, 0) == 0;
    }
    if (!skip) out << line << "\n";
  }
  return to;
}

}  // namespace joule::testing
