// SPDX-License-Identifier: Apache-2.0
#pragma once
// The energy a drive spent, from its cyclic feedback: the encoder position (0x6064, exact
// increments at the motor) and the current (0x6078, or the torque 0x6077 over K) sampled at each
// SYNC, and, where the drive offers it, the current's mean over the period (a vendor object).
//
// A drive that interpolates its setpoints changes its current inside a period, and in steps at
// the SYNC itself (its interpolated acceleration is not continuous there): a sample at the SYNC
// sees the current just before the step. So:
//  - with the period's mean current m and the sample b at its end, the current is taken as linear
//    from 2m − b to b over the period (a step at the SYNC allowed):
//      copper      r·h·(m² + (b − m)²/3)
//      mechanical  K·m·Δθ                      ∫ K·i dθ, the current over the same interval
//  - with the samples alone, as linear from the previous sample a to b:
//      copper      r·h·(a² + ab + b²)/3
//      mechanical  K·(a + b)/2·Δθ
//    and the step the samples cannot see is in the error bound, not in the figure.
//  electrical = copper + mechanical (ideal regeneration); without regeneration
//  ∫ max(0, r·i(t)² + K·i(t)·Δθ/h) dt over the same linear current, in closed form.
// Δθ is the exact encoder increment: no velocity object (an average over some other interval)
// enters a product. `current_delay_s` moves a sample taken before the SYNC to the SYNC.
//
// Each interval adds a bound of its error: half a count of current and one increment of position,
// the current's unobserved shape inside the period (its variance, or without a mean the inertial
// current of the interpolated acceleration's change), and the velocity's change over the interval.
//
// Real-time safe: no allocation, no throw; a non-finite current is skipped.

#include <cstdint>

namespace joule::daemon {

struct EnergyMeterSetup {
  double resistance_ohm = 0.0;
  double torque_constant_nm_a = 0.0;
  double radians_per_increment = 0.0;  // motor side: 2π / encoder increments per revolution
  double current_resolution_a = 0.0;   // one count of the current feedback (per mille of rated)
  double mean_resolution_a = 0.001;    // one count of the mean current (mA)
  double current_delay_s = 0.0;        // how long before the SYNC the drive sampled the current
  double period_s = 0.0;               // the SYNC period
};

// Energies with their error bounds (J), summed over intervals.
struct EnergySums {
  double copper_j = 0.0, mechanical_j = 0.0, electrical_j = 0.0, electrical_noregen_j = 0.0;
  double copper_uncertainty_j = 0.0, mechanical_uncertainty_j = 0.0;
  double electrical_uncertainty_j = 0.0, electrical_noregen_uncertainty_j = 0.0;
  std::uint32_t intervals = 0;
  std::uint32_t periods = 0;  // the SYNC periods the intervals span (more than intervals: lost samples)
  void add(const EnergySums& o) noexcept;
};

class EnergyMeter {
 public:
  EnergyMeter() = default;
  explicit EnergyMeter(const EnergyMeterSetup& s) noexcept : s_(s) {}

  // One sample, `periods` SYNC periods after the previous one (a lost TPDO makes it more than
  // one; while the axis moves, an interval whose encoder steps show fewer periods is taken as
  // those: a late answer the SYNC count took for a gap). `mean_current_a` is the current's mean over the last period
  // (NaN when the drive does not report it); `hidden_current_a` bounds how far the current inside the interval can
  // leave the line between the samples (used without a mean). Returns the interval's energies (empty for the first
  // sample after a restart).
  EnergySums sample(std::int32_t position_increments, double current_a, double mean_current_a, unsigned periods,
                    double hidden_current_a = 0.0) noexcept;

  // The position quantisation's share at either end of a window of intervals (a move): it
  // telescopes to the mean current at the ends times one increment.
  double boundary_uncertainty_j() const noexcept {
    return s_.torque_constant_nm_a * s_.radians_per_increment * (last_mean_ < 0 ? -last_mean_ : last_mean_);
  }

  // Forget the previous sample (the drive booted again, or its position jumped).
  void restart() noexcept { have_last_ = false; }

  // Below this many increments a period the encoder cannot tell a gap from a late answer.
  static constexpr double kStepsToJudge = 8.0;

 private:
  EnergyMeterSetup s_{};
  bool have_last_ = false;
  std::int32_t last_position_ = 0;
  double last_raw_current_ = 0.0;  // as the drive reported it
  double last_current_ = 0.0;      // moved to the SYNC instant
  double last_step_rad_ = 0.0;     // the previous interval's Δθ per period (for the ω change)
  double last_mean_ = 0.0;         // the previous interval's mean current
};

}  // namespace joule::daemon
