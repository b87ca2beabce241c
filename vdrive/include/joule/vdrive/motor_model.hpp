// SPDX-License-Identifier: Apache-2.0
#pragma once
// The motor physics of joule-vdrive, and the true energy the daemon's estimate is judged by:
// J·dω/dt = K·i − b·ω − τc·sign(ω) − τL with current held constant over each step and the
// motion integrated exactly (exponential with viscous friction, linear without, split where the
// velocity crosses zero so Coulomb friction and stiction are right). Every energy is integrated
// exactly too, so electrical input = copper + mechanical and mechanical = Δ kinetic + friction
// + load to rounding.

#include <cstdint>

namespace joule::vdrive {

struct MotorParameters {
  double inertia_kg_m2 = 1e-4;
  double resistance_ohm = 1.0;
  double torque_constant_nm_a = 0.1;
  double viscous_nm_s_rad = 0.0;
  double coulomb_nm = 0.0;  // dry friction, opposes motion; holds the motor still below it
  double load_nm = 0.0;     // a constant external torque (gravity on an arm), positive opposing +ω
  double current_limit_a = 1e9;
};

struct MotorEnergy {
  double copper_j = 0.0;              // ∫ r i² dt
  double electrical_j = 0.0;          // ∫ (r i² + K i ω) dt: drawn with ideal regeneration
  double electrical_noregen_j = 0.0;  // ∫ max(0, r i² + K i ω) dt: braking energy burnt
  double mechanical_j = 0.0;          // ∫ K i ω dt: work of the motor torque
  double viscous_j = 0.0;             // ∫ b ω² dt
  double coulomb_j = 0.0;             // ∫ τc |ω| dt
  double load_j = 0.0;                // ∫ τL ω dt
};

class MotorModel {
 public:
  explicit MotorModel(const MotorParameters& p) noexcept : p_(p) {}

  // Applies `current_a` (clamped to the limit) for `dt_s` seconds.
  void step(double current_a, double dt_s) noexcept;
  // A holding brake's friction torque (0: released): dry friction on top of coulomb_nm, so an
  // engaged brake holds the motor while the net torque stays below it (its work counts as Coulomb).
  void set_brake_torque(double nm) noexcept { brake_nm_ = nm > 0.0 ? nm : 0.0; }
  double brake_torque_nm() const noexcept { return brake_nm_; }

  double position_rad() const noexcept { return position_; }
  double velocity_rad_s() const noexcept { return velocity_; }
  double current_a() const noexcept { return current_; }
  double torque_nm() const noexcept { return p_.torque_constant_nm_a * current_; }
  double kinetic_j() const noexcept { return 0.5 * p_.inertia_kg_m2 * velocity_ * velocity_; }
  const MotorEnergy& energy() const noexcept { return energy_; }
  const MotorParameters& parameters() const noexcept { return p_; }
  void reset_energy() noexcept { energy_ = {}; }

 private:
  // One piece with the friction direction fixed (sign: +1, −1) or stuck (0).
  void piece(double i, double h, int sign) noexcept;

  MotorParameters p_;
  double coulomb() const noexcept { return p_.coulomb_nm + brake_nm_; }
  double brake_nm_ = 0.0;
  double position_ = 0.0;
  double velocity_ = 0.0;
  double current_ = 0.0;
  MotorEnergy energy_{};
};

}  // namespace joule::vdrive
