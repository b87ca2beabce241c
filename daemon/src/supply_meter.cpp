// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/supply_meter.hpp"

#include <algorithm>
#include <cmath>

namespace joule::daemon {

void SupplySums::add(const SupplySums& o) noexcept {
  battery_j += o.battery_j;
  drawn_j += o.drawn_j;
  returned_j += o.returned_j;
  burnt_j += o.burnt_j;
  uncertainty_j += o.uncertainty_j;
  periods += o.periods;
}

void SupplyMeter::add(double electrical_j, double uncertainty_j) noexcept {
  if (!std::isfinite(electrical_j) || !std::isfinite(uncertainty_j)) return;
  pending_j_ += electrical_j;
  pending_uncertainty_j_ += uncertainty_j;
}

bool SupplyMeter::settle(bool busy, const std::uint32_t* moves, std::size_t move_count, double period_s,
                         SupplyWindow& out) noexcept {
  SupplySums p;
  p.periods = 1;
  const double e = pending_j_;
  if (e > 0.0) {
    p.drawn_j = e;
    p.battery_j = e / motoring_;
  } else if (e < 0.0 && brake_resistor_) {
    p.burnt_j = -e;
  } else if (e < 0.0) {
    p.returned_j = -regen_ * e;
    p.battery_j = regen_ * e;
  }
  p.uncertainty_j = pending_uncertainty_j_ / motoring_;
  pending_j_ = pending_uncertainty_j_ = 0.0;
  totals_.add(p);
  if (open_) {
    window_.sums.add(p);
    window_.duration_s += period_s;
  }
  if (busy && !open_) {
    open_ = true;
    window_ = SupplyWindow{};
    window_.supply = index_;
  }
  if (open_) {
    for (std::size_t i = 0; i < move_count; ++i) {
      if (moves[i] == 0) continue;
      const auto end = window_.moves.begin() + window_.move_count;
      if (std::find(window_.moves.begin(), end, moves[i]) != end) continue;
      if (window_.move_count == SupplyWindow::kMaxMoves) {
        window_.more_moves = true;
        continue;
      }
      window_.moves[window_.move_count++] = moves[i];
    }
  }
  if (!busy && open_) {
    open_ = false;
    out = window_;
    return true;
  }
  return false;
}

}  // namespace joule::daemon
