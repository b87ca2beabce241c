// SPDX-License-Identifier: Apache-2.0
#pragma once
// Table 2 of the paper (Li Zhiguo et al., "Research on Acc/Dec Algorithms Based on Energy
// Optimization") with its published values, so that they can be shown beside the correct ones.

#include <span>
#include <string_view>

#include "joule/profiles/kind.hpp"

namespace joule::profiles {

struct PublishedValue {
  double value = 0.0;
  int decimals = 0;  // as printed, so rounding is not mistaken for an error
};

struct PaperTableRow {
  std::string_view row;  // "optimal timing", "larger energy A", "larger energy B"
  Kind kind;
  Timing timing;
  PublishedValue m;
  PublishedValue percent;  // M/12 − 1, in percent
};

std::span<const PaperTableRow> paper_table2() noexcept;

// Whether `correct` rounds to the published value at its printed precision.
bool matches_published(const PublishedValue& published, double correct) noexcept;

}  // namespace joule::profiles
