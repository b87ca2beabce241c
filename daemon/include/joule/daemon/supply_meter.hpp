// SPDX-License-Identifier: Apache-2.0
#pragma once
// The measured energy of a shared supply (config dc_buses): the axes on one DC bus draw from it
// together, so what it gives is the energy of their summed power. Each period the axes'
// measured electrical energy (their feedback intervals, energy_meter.hpp) is summed: positive,
// drawn at the motoring efficiency; negative, braking that no other axis took, back at the
// regeneration efficiency or, with a brake resistor, burnt. A busy period (any of its axes
// moving, until all rest) is a window, with the moves it held, for the records.
//
// Real-time safe: no allocation, no throw (Machine steps it in the real-time thread).

#include <array>
#include <cstddef>
#include <cstdint>

#include "joule/config/config.hpp"

namespace joule::daemon {

struct SupplySums {
  double battery_j = 0.0;      // drawn / η_m − returned
  double drawn_j = 0.0;        // Σ max(ΣE, 0) over the periods
  double returned_j = 0.0;     // η_r Σ max(−ΣE, 0)
  double burnt_j = 0.0;        // Σ max(−ΣE, 0) with a brake resistor
  double uncertainty_j = 0.0;  // of the battery figure: the axes' bounds over η_m
  std::uint64_t periods = 0;
  void add(const SupplySums& o) noexcept;
};

// A busy period of one supply: the moves its axes ran in it (the first kMaxMoves), its energy.
struct SupplyWindow {
  static constexpr std::size_t kMaxMoves = 8;
  std::uint8_t supply = 0;  // index into Config::dc_buses
  std::array<std::uint32_t, kMaxMoves> moves{};
  std::uint8_t move_count = 0;
  bool more_moves = false;  // more than kMaxMoves
  SupplySums sums{};
  double duration_s = 0.0;
};

struct SupplyStatus {
  std::uint8_t count = 0;
  std::array<SupplySums, config::kMaxDcBuses> totals{};  // since jouled started
  std::array<bool, config::kMaxDcBuses> busy{};
  std::uint64_t windows_dropped = 0;  // the worker took none for 64 windows
};

class SupplyMeter {
 public:
  SupplyMeter() = default;
  SupplyMeter(std::uint8_t index, double regen_efficiency, double motoring_efficiency, bool brake_resistor) noexcept
      : index_(index), regen_(regen_efficiency), motoring_(motoring_efficiency), brake_resistor_(brake_resistor) {}

  // An axis's electrical energy of this period (and its bound).
  void add(double electrical_j, double uncertainty_j) noexcept;
  // The period ends: its sum counted. `busy` and the moves running are the axes' now. True when
  // this ends a window (`out` then holds it).
  bool settle(bool busy, const std::uint32_t* moves, std::size_t move_count, double period_s,
              SupplyWindow& out) noexcept;
  const SupplySums& totals() const noexcept { return totals_; }
  bool busy() const noexcept { return open_; }

 private:
  std::uint8_t index_ = 0;
  double regen_ = 1.0, motoring_ = 1.0;
  bool brake_resistor_ = false;
  double pending_j_ = 0.0, pending_uncertainty_j_ = 0.0;
  SupplySums totals_{};
  bool open_ = false;
  SupplyWindow window_{};
};

}  // namespace joule::daemon
