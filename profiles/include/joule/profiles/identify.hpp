// SPDX-License-Identifier: Apache-2.0
#pragma once
// The motor's mechanics from a run: inertia J, viscous friction b, Coulomb friction τc and a
// constant load τL (gravity: it does not change sign with the motion), fitted by linear least
// squares to the torque the drive's current gives, at the motor shaft:
//
//   K·i = J·α + b·ω + τc·sign(ω) + τL
//
// ω and α come from the encoder positions alone, by central differences smoothed with the same
// window as the torque (the same linear filter on both sides keeps the equation exact for the
// linear terms). Samples moving slower than a dead band are left out (sign(ω) and static friction
// are unknown there), and so is every window that holds a missing or repeated sample. Standard
// errors allow for the correlation the smoothing window puts between neighbouring residuals.

#include <cstddef>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace joule::profiles {

struct IdentifySample {
  double position_rad = 0.0;  // motor shaft
  double torque_nm = 0.0;     // K·i at the motor shaft, i as sampled with the position
  bool valid = true;          // false: missing or repeated feedback for this period
  // K·ī, ī the current's mean over the period that ends at this sample, where the drive streams
  // it (NaN otherwise). Preferred: a drive's current ripples within the period (its interpolation
  // between SYNCs), and the mean of the two periods around a sample is what the central
  // difference of the positions describes.
  double torque_mean_nm = std::numeric_limits<double>::quiet_NaN();
};

struct IdentifyOptions {
  double period_s = 0.002;      // between samples
  double current_lead_s = 0.0;  // how long before the position the drive samples its current (0..period)
  std::size_t half_window = 8;  // the smoothing window has 2·half_window + 1 samples
  double dead_band = 0.05;      // |ω| below this fraction of the largest |ω| is left out
  double max_inertia_rel_stderr = 0.05;
  double max_friction_stderr = 0.05;  // b·ω, τc and τL: stderr at most this fraction of the torque's rms
  // The speed the model will be used at (the axis's limit, at the motor): b's error counts there.
  // 0: the excitation's rms speed.
  double speed_rad_s = 0.0;
  double max_condition = 1e6;  // of the column-scaled regressor matrix
};

struct MotorFit {
  double inertia_kg_m2 = 0.0, viscous_nm_s_rad = 0.0, coulomb_nm = 0.0, load_nm = 0.0;
  double inertia_stderr = 0.0, viscous_stderr = 0.0, coulomb_stderr = 0.0, load_stderr = 0.0;
  double r2 = 0.0;
  double condition = 0.0;
  double rms_torque_nm = 0.0, rms_residual_nm = 0.0;
  double max_speed_rad_s = 0.0, max_acceleration_rad_s2 = 0.0;
  std::size_t samples = 0, used = 0;
  // Why the fit must not be applied: which parameter is not determined and why. Empty when good.
  std::string problem;
  // The used samples, in order: the smoothed torque and the fitted one (for a plot).
  std::vector<double> measured_nm, fitted_nm;
};

// Throws std::invalid_argument for options out of range. Too few usable samples, or regressors
// that do not separate the parameters, give a fit whose `problem` says so.
MotorFit identify_motor(std::span<const IdentifySample> samples, const IdentifyOptions& options = {});

}  // namespace joule::profiles
