// SPDX-License-Identifier: Apache-2.0
// joule-vdrive's DC link: each servo step's energies of its drives summed, then drawn, returned
// or burnt; a slot settles once every drive has passed it, a drive that stops stepping is not
// waited for, and a late step is never lost.
#include "joule/vdrive/dc_link.hpp"

#include <gtest/gtest.h>

#include <random>

#include "seed.hpp"

namespace joule::vdrive {
namespace {

using namespace std::chrono_literals;
using TimePoint = DcLink::TimePoint;

TimePoint at_step(int k) { return TimePoint{} + std::chrono::nanoseconds{62'500} * k + 1s; }

TEST(DcLink, braking_feeds_the_other_drive_and_only_the_rest_goes_back_or_is_burnt) {
  DcLink link("test-share");
  link.set_motoring_efficiency(0.8);
  link.set_regen_efficiency(0.5);
  const std::size_t a = link.join(), b = link.join();
  // Step 0: a draws 3 J, b brakes 1 J: 2 J drawn. Step 1: a 1 J, b −3 J: 2 J braking, 1 J back.
  link.add(a, at_step(0), 3.0);
  link.add(b, at_step(0), -1.0);
  link.add(a, at_step(1), 1.0);
  link.add(b, at_step(1), -3.0);
  link.add(a, at_step(2), 0.0);  // both past step 1
  link.add(b, at_step(2), 0.0);
  link.add(a, at_step(3), 0.0);
  DcLinkTotals t = link.totals();
  EXPECT_DOUBLE_EQ(t.drawn_j, 2.0);
  EXPECT_DOUBLE_EQ(t.returned_j, 1.0);
  EXPECT_DOUBLE_EQ(t.burnt_j, 0.0);
  EXPECT_DOUBLE_EQ(t.battery_j, 2.0 / 0.8 - 1.0);
  link.set_brake_resistor(true);
  link.add(b, at_step(3), -4.0);
  link.add(a, at_step(4), 0.0);
  link.add(b, at_step(4), 0.0);
  t = link.totals();
  EXPECT_DOUBLE_EQ(t.burnt_j, 4.0);
  EXPECT_DOUBLE_EQ(t.returned_j, 1.0);
}

TEST(DcLink, a_drive_that_stops_stepping_is_not_waited_for_and_nothing_is_lost) {
  const std::uint64_t seed = testing::test_seed("DcLink.a_drive_that_stops_stepping");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> e(-1.0, 1.0);
  DcLink link("test-silent");
  const std::size_t a = link.join();
  (void)link.join();  // never steps
  double sum = 0.0;
  for (int k = 0; k < 100'000; ++k) {  // three seconds: beyond the ring, and late steps now and then
    const double x = e(rng);
    sum += x;
    link.add(a, at_step(k - ((k % 97) == 0 ? 5 : 0)), x);
  }
  const DcLinkTotals t = link.totals();
  // Every step but the last few settled once the silent drive was left out.
  EXPECT_NEAR(t.drawn_j - t.returned_j - t.burnt_j, sum, 3.0) << "seed " << seed;
  EXPECT_GT(t.drawn_j, 1000.0);
}

TEST(DcLink, drives_on_several_buses_share_a_link_by_name) {
  const auto one = DcLink::named("test-named"), two = DcLink::named("test-named");
  EXPECT_EQ(one.get(), two.get());
  EXPECT_NE(DcLink::named("test-other").get(), one.get());
}

}  // namespace
}  // namespace joule::vdrive
