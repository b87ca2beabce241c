// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/paper_table.hpp"

#include <array>
#include <cmath>

namespace joule::profiles {
namespace {

constexpr std::array kRows{
    PaperTableRow{"optimal timing", Kind::kTrapezoid, {1.0 / 3.0, 0.0, 1.0}, {13.5, 1}, {12.5, 1}},
    PaperTableRow{"optimal timing", Kind::kQuadraticSpline, {1.0 / 6.0, 0.0, 1.0}, {18.0, 0}, {50.0, 0}},
    PaperTableRow{"optimal timing", Kind::kSCurve, {0.01, 0.32, 1.0}, {13.779, 3}, {14.83, 2}},
    PaperTableRow{"optimal timing", Kind::kAsCurve, {0.01, 0.35, 0.98}, {13.771, 3}, {14.76, 2}},
    PaperTableRow{"larger energy A", Kind::kTrapezoid, {1.0 / 7.0, 0.0, 1.0}, {19.06, 2}, {58.8, 1}},
    PaperTableRow{"larger energy A", Kind::kQuadraticSpline, {1.0 / 7.0, 0.0, 1.0}, {18.29, 2}, {52.44, 2}},
    PaperTableRow{"larger energy A", Kind::kSCurve, {1.0 / 7.0, 2.0 / 7.0, 1.0}, {17.86, 2}, {48.83, 2}},
    PaperTableRow{"larger energy A", Kind::kAsCurve, {0.1, 0.2, 1.5}, {17.78, 2}, {48.17, 2}},
    PaperTableRow{"larger energy B", Kind::kTrapezoid, {1.0 / 9.0, 0.0, 1.0}, {22.78, 2}, {89.8, 1}},
    PaperTableRow{"larger energy B", Kind::kQuadraticSpline, {1.0 / 9.0, 0.0, 1.0}, {108.0, 0}, {800.0, 0}},
    PaperTableRow{"larger energy B", Kind::kSCurve, {1.0 / 9.0, 2.0 / 9.0, 1.0}, {16.875, 3}, {40.63, 2}},
    PaperTableRow{"larger energy B", Kind::kAsCurve, {0.01, 0.02, 15.0}, {76.95, 2}, {541.25, 2}},
};

}  // namespace

std::span<const PaperTableRow> paper_table2() noexcept { return kRows; }

bool matches_published(const PublishedValue& published, double correct) noexcept {
  const double half_unit = 0.5 * std::pow(10.0, -published.decimals);
  return std::abs(correct - published.value) <= half_unit * (1.0 + 1e-9);
}

}  // namespace joule::profiles
