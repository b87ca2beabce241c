// SPDX-License-Identifier: Apache-2.0
// The cycle's frames against the bus's bitrate and SYNC period: its load, how many axes fit, and
// when in the period a kernel-SYNC cycle runs.
#include <algorithm>

#include "joule/config/config.hpp"

namespace joule::config {

unsigned frame_bits(unsigned dlc) noexcept {
  // SOF, 11-bit id, RTR, IDE, r0, DLC, data, CRC 15 = 34 + 8 dlc bits that are stuffed, plus CRC
  // delimiter, ACK, EOF and interframe space (13); worst case one stuff bit per 4 bits.
  const unsigned stuffed = 34 + 8 * dlc;
  return stuffed + (stuffed - 1) / 4 + 13;
}

namespace {
struct CycleBits {
  double sync = 0, tpdos = 0, rpdos = 0;
};
// SYNC (with its counter where configured), then per axis the RPDO (6 bytes), TPDO 1 (8, or 6
// without current) and TPDO 2 (velocity, and the mean current where configured; a drive's fixed
// PDOs may have none).
unsigned axis_tpdo_bits(const AxisConfig& a) noexcept {
  const drives::PdoLayout& l = a.pdo_layout;
  const bool current = !l.fixed || l.current != drives::CurrentFeedback::kNone;
  return frame_bits(current ? 8 : 6) + (l.velocity_tpdo != 0 ? frame_bits(a.current_mean_index != 0 ? 8 : 4) : 0);
}
CycleBits cycle_bits(const Config& c, std::size_t bus) noexcept {
  CycleBits b;
  b.sync = frame_bits(c.buses[bus].sync_counter != 0 ? 1 : 0);
  for (const AxisConfig& a : c.axes) {
    if (a.bus != bus) continue;
    b.rpdos += frame_bits(6);
    b.tpdos += axis_tpdo_bits(a);
  }
  return b;
}
}  // namespace

double cycle_bus_load(const Config& c, std::size_t bus) noexcept {
  const CycleBits b = cycle_bits(c, bus);
  const BusConfig& bc = c.buses[bus];
  const double period_s = static_cast<double>(bc.sync_period.count()) / 1e6;
  return (b.sync + b.tpdos + b.rpdos) / (static_cast<double>(bc.bitrate) * period_s);
}

std::size_t max_axes(const Config& c, std::size_t bus) noexcept {
  const CycleBits b = cycle_bits(c, bus);
  const BusConfig& bc = c.buses[bus];
  double heaviest = 0.0;
  for (const AxisConfig& a : c.axes) {
    if (a.bus != bus) continue;
    heaviest = std::max(heaviest, double(frame_bits(6) + axis_tpdo_bits(a)));
  }
  if (heaviest <= 0.0) return 0;
  const double budget = static_cast<double>(bc.bitrate) * static_cast<double>(bc.sync_period.count()) / 1e6 - b.sync;
  return budget <= 0.0 ? 0 : static_cast<std::size_t>(budget / heaviest);
}

std::chrono::nanoseconds cycle_phase(const Config& c, std::size_t bus) noexcept {
  // As early as the TPDOs allow: the RPDOs then go in the synchronous window after the SYNC, as
  // CiA 301 has synchronous PDOs, and a late wake-up has the rest of the period before it misses
  // the next SYNC.
  const CycleBits b = cycle_bits(c, bus);
  const double period_ns = static_cast<double>(c.buses[bus].sync_period.count()) * 1e3;
  const double ns_per_bit = 1e9 / static_cast<double>(c.buses[bus].bitrate);
  const double tpdos_end = (b.sync + b.tpdos) * ns_per_bit;
  const double rpdos = b.rpdos * ns_per_bit;
  const double margin = std::max(100e3, 0.1 * period_ns);
  const double phase =
      std::clamp(tpdos_end + margin, 0.1 * period_ns, std::max(0.1 * period_ns, period_ns - rpdos - margin));
  return std::chrono::nanoseconds{static_cast<std::int64_t>(phase)};
}

}  // namespace joule::config
