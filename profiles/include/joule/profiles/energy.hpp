// SPDX-License-Identifier: Apache-2.0
#pragma once
// The energy a move costs a motor: the model of the paper extended by friction, load and
// standby power. Torque at the motor τ = J·α_m + b·ω_m + τ0·sign(θ), current i = τ/K_M.

#include <span>
#include <string>

#include "joule/profiles/profile.hpp"

namespace joule::profiles {

// What a plan minimises: the copper loss (the paper's objective, the default), or the energy drawn
// from the supply (a battery): ∫ max(P, 0)/η_m + η_r·min(P, 0) dt with P = r i² + τ ω the
// motor's electrical power (friction and load included), plus the standby power.
enum class Objective { kCopper, kBattery };

struct Motor {
  double inertia_kg_m2 = 0.0;         // J, total at the motor shaft
  double resistance_ohm = 0.0;        // r: copper loss = r·i² of the current the drive reports
  double torque_constant_nm_a = 0.0;  // K_M
  double viscous_nm_s_rad = 0.0;      // b, at the motor shaft
  double constant_torque_nm = 0.0;    // τ0: Coulomb friction plus load, at the motor shaft
  double gear_ratio = 1.0;            // motor radians per axis radian; profiles are axis-side
  double standby_power_w = 0.0;       // P0: electronics and holding, paid for the whole move
  Objective objective = Objective::kCopper;
  double regen_efficiency = 1.0;     // η_r in [0, 1]: the share of braking power the supply gets back (0: a resistor)
  double motoring_efficiency = 1.0;  // η_m in (0, 1]: of the drive and supply when the motor draws power

  // Empty when usable, else which parameter is wrong and its range.
  std::string validate() const;
};

struct Energy {
  double copper_j = 0.0;              // ∫ r i² dt
  double mechanical_j = 0.0;          // ∫ τ ω_m dt: friction and load work (kinetic energy returns)
  double electrical_j = 0.0;          // copper + mechanical: drawn with ideal regeneration
  double electrical_noregen_j = 0.0;  // ∫ max(0, r i² + K i ω_m) dt: braking energy burnt
  double standby_j = 0.0;             // P0 · T
  // ∫ max(P, 0)/η_m + η_r·min(P, 0) dt: what the supply gives at the motor's efficiencies (standby apart).
  double battery_j = 0.0;
  double total_j() const noexcept { return electrical_j + standby_j; }
};

// What the motor's objective counts, for choosing a duration: the electrical energy with ideal
// regeneration plus standby (copper: the paper's model extended), or the battery's plus standby.
double objective_j(const Energy& e, const Motor& motor) noexcept;

// Closed forms for copper and mechanical energy, exact piecewise quadrature for the
// no-regeneration case. A move with θ = 0 costs only standby.
Energy energy(const Profile& profile, const Motor& motor) noexcept;

// The motor's electrical power r i² + K i ω_m at `t_s` into the move (at rest before and after it:
// no power, the constant torque being friction that holds).
double electrical_power_w(const Profile& profile, const Motor& motor, double t_s) noexcept;

// Axes whose drives share one supply (a DC bus): the supply pays for their summed power. Motoring
// power is drawn at motoring_efficiency; braking power feeds the other axes first, and what is
// left goes back at regen_efficiency, or with a brake resistor is burnt.
struct Supply {
  double regen_efficiency = 1.0, motoring_efficiency = 1.0;
  bool brake_resistor = false;
};
struct SupplyAxis {
  const Profile* profile = nullptr;
  const Motor* motor = nullptr;
};
struct SupplyEnergy {
  double battery_j = 0.0;       // drawn / η_m − returned: what the supply gives, net
  double drawn_j = 0.0;         // ∫ max(ΣP, 0) dt at the bus
  double returned_j = 0.0;      // η_r ∫ max(−ΣP, 0) dt: back into the supply
  double burnt_j = 0.0;         // ∫ max(−ΣP, 0) dt into the brake resistor
  double axes_battery_j = 0.0;  // the same axes each on a supply of its own (Energy::battery_j summed)
};
// Over [0, duration_s], in `pieces` intervals of 5-point Gauss quadrature split where ΣP changes
// sign (each profile from its own 0; rest after its end).
SupplyEnergy supply_energy(std::span<const SupplyAxis> axes, const Supply& supply, double duration_s,
                           int pieces = 2000) noexcept;

// Copper loss of the inertial torque alone, as the paper's model: M r J² θ_m² / (K² T³).
double paper_copper_j(const Profile& profile, const Motor& motor) noexcept;

}  // namespace joule::profiles
