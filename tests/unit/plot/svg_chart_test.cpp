// SPDX-License-Identifier: Apache-2.0
#include "joule/plot/svg_chart.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <regex>
#include <stdexcept>

namespace joule::plot {
namespace {

std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + what.size())) ++n;
  return n;
}

TEST(TickStep, is_one_two_or_five_times_a_power_of_ten) {
  EXPECT_DOUBLE_EQ(tick_step(1.0), 0.2);
  EXPECT_DOUBLE_EQ(tick_step(6.0), 1.0);
  EXPECT_DOUBLE_EQ(tick_step(0.003), 0.0005);
  EXPECT_DOUBLE_EQ(tick_step(250.0), 50.0);
  EXPECT_DOUBLE_EQ(tick_step(0.0), 1.0);
  EXPECT_DOUBLE_EQ(tick_step(std::numeric_limits<double>::quiet_NaN()), 1.0);
}

TEST(SvgChart, signed_values_get_negative_ticks_and_a_zero_line) {
  const Chart c{"t", "time (s)", {{"current (A)", {{"i", {0, 1, 2}, {-0.7, 0.2, 0.9}, "", 1.5, ""}}}}, ""};
  const std::string s = svg(c);
  EXPECT_NE(s.find(">-0.5<"), std::string::npos) << s;
  EXPECT_NE(s.find(">0<"), std::string::npos);
  EXPECT_NE(s.find("stroke='#888'"), std::string::npos);  // the zero line
  EXPECT_GE(count(s, "class='tick'"), 8U);
  EXPECT_NE(s.find("current (A)"), std::string::npos);
  EXPECT_NE(s.find("time (s)"), std::string::npos);
}

TEST(SvgChart, a_value_that_is_not_finite_breaks_the_line_and_labels_are_escaped) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Chart c{"a <b> & 'c'", "x", {{"y", {{"s<1>", {0, 1, 2, 3, 4}, {1, 2, nan, 3, 4}, "", 1, ""}}}}, ""};
  const std::string s = svg(c);
  EXPECT_EQ(count(s, "<polyline"), 2U);
  EXPECT_NE(s.find("a &lt;b&gt; &amp; &apos;c&apos;"), std::string::npos);
  EXPECT_NE(s.find("s&lt;1&gt;"), std::string::npos);
  EXPECT_EQ(s.find("nan"), std::string::npos);
}

TEST(SvgChart, empty_and_constant_panels_still_get_axes) {
  const Chart c{"", "x", {{"empty", {}}, {"flat", {{"f", {0, 1}, {5, 5}, "", 1, ""}}}}, ""};
  const std::string s = svg(c);
  EXPECT_EQ(count(s, "fill='none' stroke='#444'"), 2U);
  EXPECT_EQ(s.find("nan"), std::string::npos);
  EXPECT_EQ(s.find("inf"), std::string::npos);
}

TEST(SvgChart, series_of_unequal_length_are_refused) {
  const Chart c{"", "x", {{"y", {{"bad", {0, 1}, {1}, "", 1, ""}}}}, ""};
  EXPECT_THROW((void)svg(c), std::invalid_argument);
}

TEST(MakeDistinguishable, the_first_is_widest_and_each_has_its_own_dash) {
  std::vector<Series> s(4);
  make_distinguishable(s);
  for (std::size_t i = 1; i < s.size(); ++i) {
    EXPECT_LT(s[i].width, s[i - 1].width);
    EXPECT_NE(s[i].dash, s[i - 1].dash);
  }
  EXPECT_TRUE(s[0].dash.empty());
}

}  // namespace
}  // namespace joule::plot
