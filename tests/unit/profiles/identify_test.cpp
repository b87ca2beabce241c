// SPDX-License-Identifier: Apache-2.0
// The motor identification against an independent simulation: a rigid motor with viscous and
// Coulomb friction and a constant load, integrated finely, tracking s-curve moves back and forth
// under a stiff PD loop; the samples are what a drive reports at each SYNC (the encoder's
// increments, the current quantised per mille of rated). Seeded random motors over the issue's
// ranges; J within 2 %, b, τc, τL within 5 % or two standard errors.
#include "joule/profiles/identify.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "joule/profiles/plan.hpp"
#include "seed.hpp"

namespace joule::profiles {
namespace {

struct Truth {
  double inertia, viscous, coulomb, load, torque_constant = 0.1, rated_current = 3.0;
};

// Moves of ±travel at several durations, with holds; returns the samples at `period`.
// `lead_steps`: the current is sampled that many integration steps before the position.
// `ripple_nm`: a torque ripple at the SYNC rate (a drive's interpolation between setpoints),
// really applied; the period's mean current is reported beside the sampled one.
std::vector<IdentifySample> run(const Truth& m, double travel, double fastest_s, double period, double increments,
                                std::mt19937_64& rng, int lead_steps = 0, double ripple_nm = 0.0) {
  std::vector<Profile> moves;
  for (double f : {1.0, 1.6, 2.5, 4.0}) {
    moves.push_back(plan_move(Kind::kSCurve, travel, f * fastest_s).profile);
    moves.push_back(plan_move(Kind::kSCurve, -travel, f * fastest_s).profile);
  }
  const int sub = 32;  // integration steps per sample
  const double h = period / sub;
  double theta = 0, omega = 0, start = 0;
  std::vector<IdentifySample> out;
  const double wn = 2 * 3.141592653589793 * 60.0;    // a stiff loop: 60 Hz
  std::normal_distribution<double> noise(0.0, 0.3);  // ±0.3 per mille of current noise before quantising
  for (const Profile& p : moves) {
    const int steps = static_cast<int>(std::ceil((p.duration() + 0.15) / period));
    for (int k = 0; k < steps; ++k) {
      double tau_cmd = 0, tau_sampled = 0, tau_sum = 0;
      for (int s = 0; s < sub; ++s) {
        const double t = (k * sub + s) * h;
        const State r = p.at(std::min(t, p.duration()));
        const double ref_pos = start + r.position, ref_vel = t < p.duration() ? r.velocity : 0.0;
        const double ref_acc = t < p.duration() ? r.acceleration : 0.0;
        // Feedforward of the true model plus PD: the current the drive would command.
        tau_cmd = m.inertia * (ref_acc + 2 * 0.9 * wn * (ref_vel - omega) + wn * wn * (ref_pos - theta)) +
                  m.viscous * omega + m.load +
                  m.coulomb * (ref_vel > 0   ? 1
                               : ref_vel < 0 ? -1
                                             : 0);
        tau_cmd += ripple_nm * std::sin(2 * 3.141592653589793 * (s + 0.5) / sub + 1.0);
        tau_sum += tau_cmd;
        if (s == sub - lead_steps) tau_sampled = tau_cmd;
        const double friction = m.viscous * omega + m.coulomb * (omega > 1e-9 ? 1 : omega < -1e-9 ? -1 : 0);
        const double accel = (tau_cmd - friction - m.load) / m.inertia;
        omega += accel * h;
        theta += omega * h;
      }
      {  // the current at the sampling instant, as the drive latches it with the position at SYNC
        const double t = static_cast<double>((k + 1) * sub) * h;
        const State r = p.at(std::min(t, p.duration()));
        const double ref_pos = start + r.position, ref_vel = t < p.duration() ? r.velocity : 0.0;
        const double ref_acc = t < p.duration() ? r.acceleration : 0.0;
        tau_cmd = m.inertia * (ref_acc + 2 * 0.9 * wn * (ref_vel - omega) + wn * wn * (ref_pos - theta)) +
                  m.viscous * omega + m.load +
                  m.coulomb * (ref_vel > 0   ? 1
                               : ref_vel < 0 ? -1
                                             : 0);
        if (lead_steps == 0) tau_sampled = tau_cmd + ripple_nm * std::sin(1.0);
      }
      const double quantum = m.rated_current / 1000.0;
      const double current = std::round((tau_sampled / m.torque_constant) / quantum + noise(rng)) * quantum;
      IdentifySample s;
      s.position_rad = std::round(theta / (2 * 3.141592653589793) * increments) * 2 * 3.141592653589793 / increments;
      s.torque_nm = current * m.torque_constant;
      s.torque_mean_nm = ripple_nm != 0.0
                             ? std::round((tau_sum / sub / m.torque_constant) / quantum) * quantum * m.torque_constant
                             : std::numeric_limits<double>::quiet_NaN();
      out.push_back(s);
    }
    start += p.theta();
  }
  return out;
}

TEST(Identify, random_motors_over_wide_ranges_are_identified_within_the_issues_tolerances) {
  const std::uint64_t seed = joule::testing::test_seed("identify_random_motors");
  std::mt19937_64 rng(seed);
  int cases = 0;
  for (int c = 0; c < 40; ++c) {
    Truth m{joule::testing::log_uniform(rng, 1e-5, 1e-2), joule::testing::uniform(rng, 0.0, 1e-3),
            joule::testing::uniform(rng, 0.0, 0.05), joule::testing::uniform(rng, -0.05, 0.05)};
    // A travel and speed such that the acceleration torque is a fair share of the rated torque.
    const double rated_torque = m.rated_current * m.torque_constant;
    const double travel = 6.0;
    const double accel = 0.4 * rated_torque / m.inertia;  // rad/s² at the motor
    const double fastest = std::max(0.15, 2.2 * std::sqrt(travel / accel));
    const auto samples = run(m, travel, fastest, 0.002, 1 << 20, rng);
    const MotorFit f = identify_motor(samples, IdentifyOptions{});
    SCOPED_TRACE(::testing::Message() << "seed " << seed << " case " << c << ": J " << m.inertia << " b " << m.viscous
                                      << " tc " << m.coulomb << " tl " << m.load);
    EXPECT_TRUE(f.problem.empty()) << f.problem;
    EXPECT_NEAR(f.inertia_kg_m2, m.inertia, 0.02 * m.inertia);
    auto within = [](double got, double want, double stderr_, double scale) {
      return std::abs(got - want) <= std::max({0.05 * std::abs(want), 2 * stderr_, 1e-3 * scale});
    };
    EXPECT_TRUE(within(f.viscous_nm_s_rad, m.viscous, f.viscous_stderr, rated_torque / f.max_speed_rad_s))
        << f.viscous_nm_s_rad << " ± " << f.viscous_stderr;
    EXPECT_TRUE(within(f.coulomb_nm, m.coulomb, f.coulomb_stderr, rated_torque))
        << f.coulomb_nm << " ± " << f.coulomb_stderr;
    EXPECT_TRUE(within(f.load_nm, m.load, f.load_stderr, rated_torque)) << f.load_nm << " ± " << f.load_stderr;
    EXPECT_GT(f.r2, 0.99);
    ++cases;
  }
  EXPECT_EQ(cases, 40);
}

// A friction below zero by more than three standard errors is not a motor's: the fit names it as
// a biased measurement, and nothing is clamped to zero silently.
TEST(Identify, a_negative_friction_is_named_as_a_biased_measurement) {
  std::mt19937_64 rng(7);
  const double travel = 6.0, rated_torque = 0.3;
  const double fastest = std::max(0.15, 2.2 * std::sqrt(travel / (0.4 * rated_torque / 1e-4)));
  const MotorFit b = identify_motor(run({1e-4, -2e-4, 0.01, 0.0}, travel, fastest, 0.002, 1 << 20, rng));
  EXPECT_LT(b.viscous_nm_s_rad, -3 * b.viscous_stderr);
  EXPECT_THAT(b.problem, ::testing::HasSubstr("viscous friction came out negative"));
  EXPECT_THAT(b.problem, ::testing::HasSubstr("which no motor has"));
  const MotorFit c = identify_motor(run({1e-4, 1e-4, -0.01, 0.0}, travel, fastest, 0.002, 1 << 20, rng));
  EXPECT_THAT(c.problem, ::testing::HasSubstr("Coulomb friction came out negative"));
  const MotorFit fine = identify_motor(run({1e-4, 1e-4, 0.01, 0.0}, travel, fastest, 0.002, 1 << 20, rng));
  EXPECT_TRUE(fine.problem.empty()) << fine.problem;
}

TEST(Identify, an_excitation_that_never_moves_or_never_accelerates_is_refused_with_the_reason) {
  std::vector<IdentifySample> still(2000);
  for (auto& s : still) s.torque_nm = 0.01;
  EXPECT_THAT(identify_motor(still).problem, ::testing::HasSubstr("usable samples"));
  // Constant speed in one direction only: inertia, Coulomb and load cannot be told apart.
  std::vector<IdentifySample> cruise(2000);
  for (std::size_t k = 0; k < cruise.size(); ++k) {
    cruise[k].position_rad = 5.0 * 0.002 * static_cast<double>(k);
    cruise[k].torque_nm = 0.02 + 1e-4 * 5.0;
  }
  EXPECT_FALSE(identify_motor(cruise).problem.empty());
  EXPECT_THROW(identify_motor(cruise, IdentifyOptions{.period_s = 0}), std::invalid_argument);
}

TEST(Identify, a_current_sampled_before_the_position_is_moved_to_the_positions_instant) {
  std::mt19937_64 rng(11);
  const Truth m{9.3e-5, 8e-5, 0.03, -0.04};
  const int lead = 2;  // 2 of 32 steps of a 2 ms period: 125 µs early
  const auto samples = run(m, 6.0, 0.15, 0.002, 1 << 20, rng, lead);
  const MotorFit naive = identify_motor(samples);
  const MotorFit shifted = identify_motor(samples, IdentifyOptions{.current_lead_s = 0.002 * lead / 32});
  const MotorFit aligned = identify_motor(run(m, 6.0, 0.15, 0.002, 1 << 20, rng, 0));
  std::printf("viscous: true %.4g, aligned %.4g, %d steps early %.4g, shifted %.4g\n", m.viscous,
              aligned.viscous_nm_s_rad, lead, naive.viscous_nm_s_rad, shifted.viscous_nm_s_rad);
  EXPECT_GT(std::abs(naive.viscous_nm_s_rad - m.viscous), 0.05 * m.viscous) << "the test must show the bias";
  EXPECT_NEAR(shifted.viscous_nm_s_rad, m.viscous, 0.05 * m.viscous);
  EXPECT_NEAR(shifted.inertia_kg_m2, m.inertia, 0.02 * m.inertia);
}

TEST(Identify, a_ripple_at_the_sync_rate_is_averaged_out_by_the_periods_mean_current) {
  std::mt19937_64 rng(13);
  const Truth m{2e-4, 3e-4, 0.02, 0.01};
  auto samples = run(m, 6.0, 0.3, 0.002, 1 << 20, rng, 0, 0.03);
  const MotorFit mean = identify_motor(samples);
  for (auto& s : samples) s.torque_mean_nm = std::numeric_limits<double>::quiet_NaN();
  const MotorFit sampled = identify_motor(samples);
  std::printf("load: true %.4g, from the mean current %.4g, from the sampled one %.4g\n", m.load, mean.load_nm,
              sampled.load_nm);
  EXPECT_GT(std::abs(sampled.load_nm - m.load), 0.1 * m.load) << "the test must show what the ripple does";
  EXPECT_NEAR(mean.load_nm, m.load, std::max(0.05 * m.load, 2 * mean.load_stderr));
  EXPECT_NEAR(mean.inertia_kg_m2, m.inertia, 0.02 * m.inertia);
  EXPECT_NEAR(mean.viscous_nm_s_rad, m.viscous, std::max(0.05 * m.viscous, 2 * mean.viscous_stderr));
}

TEST(Identify, missing_feedback_is_left_out_not_differentiated) {
  std::mt19937_64 rng(7);
  const Truth m{1e-4, 2e-4, 0.01, 0.02};
  auto samples = run(m, 6.0, 0.4, 0.002, 1 << 20, rng);
  const MotorFit clean = identify_motor(samples);
  for (std::size_t k = 100; k < samples.size(); k += 97) {  // a lost TPDO now and then: a stale repeat
    samples[k].position_rad = samples[k - 1].position_rad;
    samples[k].valid = false;
  }
  const MotorFit holed = identify_motor(samples);
  EXPECT_LT(holed.used, clean.used);
  EXPECT_TRUE(holed.problem.empty()) << holed.problem;
  EXPECT_NEAR(holed.inertia_kg_m2, m.inertia, 0.02 * m.inertia);
}

}  // namespace
}  // namespace joule::profiles
