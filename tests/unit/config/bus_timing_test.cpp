// SPDX-License-Identifier: Apache-2.0
// The bus timing on its own: the cycle's frames against a bus's bitrate and SYNC period, for
// configurations built in code (no YAML).
#include <gtest/gtest.h>

#include "joule/config/config.hpp"

namespace joule::config {
namespace {

using namespace std::chrono_literals;

// `axes` axes on bus 0 (`mean`: each with a period-mean current object), `rest` on bus 1.
Config machine(unsigned bitrate, std::chrono::microseconds period, int axes, bool mean, int rest = 0) {
  Config c;
  c.buses.resize(2);
  for (BusConfig& b : c.buses) {
    b.bitrate = bitrate;
    b.sync_period = period;
  }
  for (int i = 0; i < axes + rest; ++i) {
    AxisConfig a;
    a.node = static_cast<unsigned>(2 + i);
    a.bus = i < axes ? 0 : 1;
    if (mean) a.current_mean_index = 0x2010;
    c.axes.push_back(a);
  }
  return c;
}

TEST(BusTiming, a_frame_counts_its_worst_case_stuff_bits_and_the_interframe_space) {
  EXPECT_EQ(frame_bits(0), 34U + 8U + 13U);
  EXPECT_EQ(frame_bits(8), 34U + 64U + (34U + 64U - 1U) / 4U + 13U);
  for (unsigned dlc = 1; dlc <= 8; ++dlc) EXPECT_GT(frame_bits(dlc), frame_bits(dlc - 1));
}

TEST(BusTiming, the_load_is_the_sync_and_each_axis_frames_over_the_period_on_its_own_bus) {
  const Config c = machine(1000000, 1000us, 2, false, 3);
  const double per_axis = frame_bits(6) + frame_bits(8) + frame_bits(4);
  EXPECT_NEAR(cycle_bus_load(c, 0), (frame_bits(0) + 2 * per_axis) / 1000.0, 1e-12);
  EXPECT_NEAR(cycle_bus_load(c, 1), (frame_bits(0) + 3 * per_axis) / 1000.0, 1e-12);
  // The mean current makes the second TPDO 8 bytes; a SYNC counter makes the SYNC 1 byte.
  Config m = machine(1000000, 1000us, 1, true);
  m.buses[0].sync_counter = 16;
  EXPECT_NEAR(cycle_bus_load(m, 0), (frame_bits(1) + frame_bits(6) + 2 * frame_bits(8)) / 1000.0, 1e-12);
  // Twice the period, half the load.
  EXPECT_NEAR(cycle_bus_load(machine(1000000, 2000us, 2, false), 0), cycle_bus_load(c, 0) / 2, 1e-12);
}

TEST(BusTiming, as_many_axes_fit_as_the_period_leaves_bits_after_the_sync) {
  for (const auto period : {1000us, 2000us, 4000us}) {
    for (const unsigned bitrate : {125000U, 500000U, 1000000U}) {
      const Config c = machine(bitrate, period, 1, true);
      const std::size_t n = max_axes(c, 0);
      const Config fits = machine(bitrate, period, static_cast<int>(n), true);
      const Config over = machine(bitrate, period, static_cast<int>(n + 1), true);
      if (n > 0) {
        EXPECT_LE(cycle_bus_load(fits, 0), 1.0) << bitrate << " bit/s, " << period.count() << " us";
      }
      EXPECT_GT(cycle_bus_load(over, 0), 1.0) << bitrate << " bit/s, " << period.count() << " us";
    }
  }
  EXPECT_EQ(max_axes(machine(1000000, 1000us, 0, false, 1), 0), 0U);  // no axis on the bus: nothing to fit
}

TEST(BusTiming, a_kernel_sync_cycle_runs_after_the_tpdos_and_leaves_the_rpdos_their_window) {
  // Loads the configuration accepts without a warning (up to 70 %).
  for (const auto& [period, axes] : {std::pair{1000us, 1}, std::pair{2000us, 3}, std::pair{5000us, 8}}) {
    const Config c = machine(1000000, period, axes, true);
    ASSERT_LE(cycle_bus_load(c, 0), 0.7);
    const double ns_per_bit = 1000.0;
    const double tpdos_end = (frame_bits(0) + axes * 2.0 * frame_bits(8)) * ns_per_bit;
    const double rpdos = axes * static_cast<double>(frame_bits(6)) * ns_per_bit;
    const double period_ns = static_cast<double>(period.count()) * 1e3;
    const auto phase = static_cast<double>(cycle_phase(c, 0).count());
    EXPECT_GT(phase, tpdos_end) << period.count();
    EXPECT_LE(phase + rpdos, period_ns) << period.count();
    EXPECT_GE(phase, 0.1 * period_ns) << period.count();
  }
}

}  // namespace
}  // namespace joule::config
