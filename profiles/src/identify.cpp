// SPDX-License-Identifier: Apache-2.0
#include "joule/profiles/identify.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace joule::profiles {
namespace {

std::string g(double v) {
  char s[32];
  std::snprintf(s, sizeof s, "%.3g", v);
  return s;
}

void check(const IdentifyOptions& o) {
  if (!(o.period_s > 0) || !std::isfinite(o.period_s))
    throw std::invalid_argument("identify: the period must be > 0 s");
  if (o.half_window < 1 || o.half_window > 1000) throw std::invalid_argument("identify: half_window must be 1..1000");
  if (!(o.dead_band >= 0 && o.dead_band < 1)) throw std::invalid_argument("identify: dead_band must be in [0, 1)");
  if (!(o.current_lead_s >= 0 && o.current_lead_s <= o.period_s)) {
    throw std::invalid_argument("identify: current_lead_s must be within one period");
  }
}

// A Hann taper of 2m+1 weights summing to 1, and the sum of their squares.
struct Window {
  std::vector<double> w;
  double sum2 = 0.0;
};
Window hann(std::size_t m) {
  Window out;
  out.w.resize(2 * m + 1);
  double sum = 0.0;
  for (std::size_t k = 0; k < out.w.size(); ++k) {
    out.w[k] = 0.5 - 0.5 * std::cos(2.0 * 3.141592653589793 * static_cast<double>(k + 1) /
                                    static_cast<double>(out.w.size() + 1));
    sum += out.w[k];
  }
  for (double& x : out.w) {
    x /= sum;
    out.sum2 += x * x;
  }
  return out;
}

// Per sample: speed and acceleration by central differences (they need the neighbours), and the
// torque at the position's instant.
struct Derivatives {
  std::vector<double> omega, alpha, torque;
  std::vector<bool> ok;
  double top_speed = 0.0;
};
Derivatives derivatives(std::span<const IdentifySample> samples, const IdentifyOptions& o) {
  const std::size_t n = samples.size();
  const double dt = o.period_s;
  // The current sampled `current_lead_s` before the position: interpolated forward to the
  // position's instant (a misalignment of a few tens of µs biases the viscous term by percents).
  const double lead = o.current_lead_s / dt;
  bool means = n > 2;
  for (const IdentifySample& s : samples) means = means && (!s.valid || std::isfinite(s.torque_mean_nm));
  Derivatives d{std::vector<double>(n, 0.0), std::vector<double>(n, 0.0), std::vector<double>(n, 0.0),
                std::vector<bool>(n, false)};
  for (std::size_t k = 1; k + 1 < n; ++k) {
    d.ok[k] = samples[k - 1].valid && samples[k].valid && samples[k + 1].valid && std::isfinite(samples[k].torque_nm) &&
              std::isfinite(samples[k + 1].torque_nm) && std::isfinite(samples[k - 1].position_rad) &&
              std::isfinite(samples[k + 1].position_rad);
    if (!d.ok[k]) continue;
    d.torque[k] = means ? 0.5 * (samples[k].torque_mean_nm + samples[k + 1].torque_mean_nm)
                        : samples[k].torque_nm + lead * (samples[k + 1].torque_nm - samples[k].torque_nm);
    d.omega[k] = (samples[k + 1].position_rad - samples[k - 1].position_rad) / (2 * dt);
    d.alpha[k] = (samples[k + 1].position_rad - 2 * samples[k].position_rad + samples[k - 1].position_rad) / (dt * dt);
    d.top_speed = std::max(d.top_speed, std::abs(d.omega[k]));
  }
  return d;
}

struct Row {
  double alpha, omega, torque;
};
// A window is used when every sample in it is whole and moves faster than the dead band in the
// same direction: the friction's sign is then the same over the whole window.
std::vector<Row> windowed_rows(const Derivatives& d, const Window& win, double dead_band) {
  const std::size_t n = d.ok.size();
  const std::size_t m = win.w.size() / 2;
  const double dead = dead_band * d.top_speed;
  std::vector<Row> rows;
  rows.reserve(n);
  for (std::size_t c = m; c + m < n; ++c) {
    bool whole = true;
    const bool forward = d.omega[c] > 0;
    Row r{0, 0, 0};
    for (std::size_t j = 0; j < win.w.size() && whole; ++j) {
      const std::size_t k = c - m + j;
      whole = d.ok[k] && std::abs(d.omega[k]) > dead && (d.omega[k] > 0) == forward;
      r.alpha += win.w[j] * d.alpha[k];
      r.omega += win.w[j] * d.omega[k];
      r.torque += win.w[j] * d.torque[k];
    }
    if (whole) rows.push_back(r);
  }
  return rows;
}

// Least squares of torque = J·α + b·ω + τc·sign(ω) + τl over the rows, with its standard errors;
// returns the rms speed of the rows.
double solve(const std::vector<Row>& rows, double sum2, MotorFit& fit) {
  const auto rn = static_cast<Eigen::Index>(rows.size());
  Eigen::MatrixXd a(rn, 4);
  Eigen::VectorXd y(rn);
  double acc_max = 0.0;
  for (Eigen::Index i = 0; i < rn; ++i) {
    const Row& r = rows[static_cast<std::size_t>(i)];
    a(i, 0) = r.alpha;
    a(i, 1) = r.omega;
    a(i, 2) = r.omega > 0 ? 1.0 : -1.0;
    a(i, 3) = 1.0;
    y(i) = r.torque;
    acc_max = std::max(acc_max, std::abs(r.alpha));
  }
  fit.max_acceleration_rad_s2 = acc_max;
  // Columns scaled to unit norm: the condition number then speaks of the excitation, not units.
  Eigen::VectorXd scale = a.colwise().norm().transpose();
  for (Eigen::Index j = 0; j < 4; ++j) {
    if (!(scale(j) > 0)) scale(j) = 1.0;
  }
  const Eigen::MatrixXd as = a * scale.cwiseInverse().asDiagonal();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(as);
  const Eigen::VectorXd sv = svd.singularValues();
  fit.condition = sv(sv.size() - 1) > 0 ? sv(0) / sv(sv.size() - 1) : std::numeric_limits<double>::infinity();
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(as);
  const Eigen::VectorXd beta = qr.solve(y).cwiseQuotient(scale);
  const Eigen::VectorXd fitted = a * beta;
  const double rss = (y - fitted).squaredNorm();
  const double tss = (y.array() - y.mean()).square().sum();
  fit.r2 = tss > 0 ? 1.0 - rss / tss : 0.0;
  fit.rms_torque_nm = std::sqrt(y.squaredNorm() / static_cast<double>(rn));
  fit.rms_residual_nm = std::sqrt(rss / static_cast<double>(rn));
  // σ² (AᵀA)⁻¹, inflated by the window's correlation length 1/Σw² (residuals of neighbouring
  // samples share most of their window).
  const double sigma2 = rss / static_cast<double>(rn - 4) / sum2;
  const Eigen::MatrixXd ata = as.transpose() * as;
  const Eigen::MatrixXd cov_scaled = ata.ldlt().solve(Eigen::MatrixXd::Identity(4, 4)) * sigma2;
  Eigen::Vector4d se;
  for (Eigen::Index j = 0; j < 4; ++j) se(j) = std::sqrt(std::max(0.0, cov_scaled(j, j))) / scale(j);
  fit.inertia_kg_m2 = beta(0);
  fit.viscous_nm_s_rad = beta(1);
  fit.coulomb_nm = beta(2);
  fit.load_nm = beta(3);
  fit.inertia_stderr = se(0);
  fit.viscous_stderr = se(1);
  fit.coulomb_stderr = se(2);
  fit.load_stderr = se(3);
  fit.measured_nm.assign(y.data(), y.data() + rn);
  fit.fitted_nm.assign(fitted.data(), fitted.data() + rn);
  return std::sqrt(a.col(1).squaredNorm() / static_cast<double>(rn));
}

// What the excitation failed to determine, in words an operator can act on ("" when nothing).
std::string judge(const MotorFit& fit, const IdentifyOptions& o, double omega_rms) {
  const double torque_scale = std::max(fit.rms_torque_nm, 1e-12);
  if (!std::isfinite(fit.condition) || fit.condition > o.max_condition) {
    return "the motion does not separate the parameters (condition number " + g(fit.condition) +
           "): move at several speeds and accelerations, in both directions";
  }
  if (!(fit.inertia_kg_m2 > 0) || fit.inertia_stderr > o.max_inertia_rel_stderr * std::abs(fit.inertia_kg_m2)) {
    return "inertia is not determined (" + g(fit.inertia_kg_m2) + " kg·m² ± " + g(fit.inertia_stderr) +
           "): the accelerations were too small for the current's resolution; allow more travel or a higher "
           "acceleration";
  }
  if (fit.viscous_stderr * std::max(omega_rms, o.speed_rad_s) > o.max_friction_stderr * torque_scale) {
    return "viscous friction is not determined (± " + g(fit.viscous_stderr) +
           " N·m·s/rad): the excitation never reached speed (top " + g(fit.max_speed_rad_s) + " rad/s at the motor" +
           (o.speed_rad_s > 0 ? " of the axis's " + g(o.speed_rad_s) : std::string()) + "); allow more travel";
  }
  if (fit.coulomb_stderr > o.max_friction_stderr * torque_scale)
    return "Coulomb friction is not determined (± " + g(fit.coulomb_stderr) + " N·m): too few moves in each direction";
  if (fit.load_stderr > o.max_friction_stderr * torque_scale)
    return "the constant load is not determined (± " + g(fit.load_stderr) + " N·m): too few moves in each direction";
  // Friction takes energy out, never puts it in: a value below zero by more than three standard
  // errors says the measured current or its timing is biased, not that the motor is odd.
  const char* biased =
      ", which no motor has: the measured current or its timing is biased (feedback.current_delay_us, the drive's "
      "current scaling, its servo's tuning)";
  if (fit.viscous_nm_s_rad < -3.0 * fit.viscous_stderr)
    return "viscous friction came out negative (" + g(fit.viscous_nm_s_rad) + " ± " + g(fit.viscous_stderr) +
           " N·m·s/rad)" + biased;
  if (fit.coulomb_nm < -3.0 * fit.coulomb_stderr)
    return "Coulomb friction came out negative (" + g(fit.coulomb_nm) + " ± " + g(fit.coulomb_stderr) + " N·m)" +
           biased;
  return "";
}

}  // namespace

MotorFit identify_motor(std::span<const IdentifySample> samples, const IdentifyOptions& o) {
  check(o);
  MotorFit fit;
  fit.samples = samples.size();
  const Window win = hann(o.half_window);
  const Derivatives d = derivatives(samples, o);
  const std::vector<Row> rows = windowed_rows(d, win, o.dead_band);
  fit.used = rows.size();
  if (rows.size() < 50) {
    fit.problem = "only " + std::to_string(rows.size()) +
                  " usable samples (moving, with whole feedback windows): the excitation was too short or never moved";
    return fit;
  }
  fit.max_speed_rad_s = d.top_speed;
  const double omega_rms = solve(rows, win.sum2, fit);
  fit.problem = judge(fit, o, omega_rms);
  return fit;
}

}  // namespace joule::profiles
