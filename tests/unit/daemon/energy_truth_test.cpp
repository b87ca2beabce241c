// SPDX-License-Identifier: Apache-2.0
// The energy jouled measures against the truth: joule-vdrive's exact integrals, over exactly the
// feedback intervals a move's record integrates. The whole matrix: CSP and CSV ×
// frictionless, viscous + Coulomb, a constant (gravity-like) load × SYNC 1, 2 and 4 ms × every
// kind at its optimal timing and the paper's A and B timings × a short fast move and a long slow
// one (moves alternate direction). For a completed move whose peak current is at least 10 % of
// rated, copper, electrical and electrical without regeneration are within 1 % of the truth and
// mechanical within 1 % of the copper loss; for every move the truth lies within the reported
// uncertainty.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "cycle_harness.hpp"
#include "energy_loads.hpp"
#include "joule/profiles/paper_table.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

using testing::Load;
using testing::name;

// The shortest acceleration or deceleration phase of a profile (a run of one sign), in s.
double shortest_phase_s(const profiles::Profile& p) {
  const double T = p.duration(), dt = T / 20000.0;
  double shortest = T, run = 0.0;
  int sign = 0;
  for (double t = 0.0; t <= T; t += dt) {
    const double a = p.at(t).acceleration;
    const int s = std::abs(a) < 1e-9 * p.peak_acceleration() ? 0 : (a > 0 ? 1 : -1);
    if (s != sign) {
      if (sign != 0) shortest = std::min(shortest, run);
      sign = s;
      run = 0.0;
    }
    run += dt;
  }
  return shortest;
}

// joule-vdrive's default motor, as the plans see it.
profiles::Motor emulated_motor() {
  profiles::Motor m;
  m.inertia_kg_m2 = 1e-4;
  m.resistance_ohm = 1.0;
  m.torque_constant_nm_a = 0.1;
  return m;
}

struct Worst {
  double copper = 0, mechanical = 0, electrical = 0, noregen = 0;  // relative to truth (mechanical: to copper)
  int checked = 0, small = 0, skipped = 0, saturated = 0, unresolved = 0;
};

class EnergyTruth : public testing::CycleTest,
                    public ::testing::WithParamInterface<std::tuple<drives::StreamMode, Load, int, bool>> {
 protected:
  std::vector<vdrive::MotorEnergy> truth_at;  // the drive's integrals before each cycle's SYNC
  std::vector<double> saturated_at;           // and its time at the current limit
  std::vector<double> kinetic_at;             // and its kinetic energy

  void SetUp() override {
    const auto [mode, load, period_ms, mean] = GetParam();
    kPeriod = std::chrono::milliseconds{period_ms};
    use_current_mean = mean;
    customise_drive = [load = load](vdrive::VirtualDriveConfig& vc) { testing::apply(load, vc); };
    // joule-vdrive reports the current of its last 16 kHz servo step: half a step before the SYNC.
    customise_axis = [](AxisSetup& a) { a.current_delay_s = 0.5 / 16000.0; };
    before_drives = [this] {
      truth_at.push_back(nodes[0].drive->motor().energy());
      saturated_at.push_back(nodes[0].drive->servo().saturated_s());
      kinetic_at.push_back(nodes[0].drive->motor().kinetic_j());
    };
  }
};

TEST_P(EnergyTruth, every_figure_within_1_percent_or_inside_its_uncertainty) {
  const auto [mode, load, period_ms, mean] = GetParam();
  start({mode});
  run_until([] { return false; }, 500ms);  // a drive just enabled settles under its load first
  const double rated_a = 3.0;
  const profiles::Motor motor = emulated_motor();
  struct Case {
    profiles::Kind kind;
    std::string timing;
  };
  std::vector<Case> cases;
  for (profiles::Kind k : profiles::kAllKinds) cases.push_back({k, "optimal"});
  for (const auto& row : profiles::paper_table2()) {
    if (row.row != "optimal timing") cases.push_back({row.kind, std::string(row.row)});
  }
  Worst w;
  double sign = 1.0;
  for (const auto& [theta, duration] : {std::pair{12.0, 0.3}, std::pair{3.0, 2.0}}) {
    for (const Case& c : cases) {
      profiles::Plan plan;
      if (c.timing == "optimal") {
        plan = profiles::plan_move(c.kind, sign * theta, duration, {}, motor);
      } else {
        for (const auto& row : profiles::paper_table2()) {
          if (row.kind == c.kind && row.row == c.timing)
            plan = profiles::plan_move(c.kind, row.timing, sign * theta, duration);
        }
      }
      sign = -sign;
      const std::uint32_t id = move(1, {plan.profile});
      const bool done = run_until([&] { return finished(id, 0) != nullptr; },
                                  std::chrono::milliseconds(static_cast<int>(duration * 1000) + 2000));
      if (!done) {
        for (const Event& ev : events)
          std::printf("  event %d reason '%s' code %u\n", static_cast<int>(ev.type),
                      std::string(to_string(ev.reason)).c_str(), ev.error_code);
      }
      ASSERT_TRUE(done) << profiles::to_string(c.kind) << " " << c.timing;
      run_until([] { return false; }, 20ms);  // hold a moment between moves
      const Event& e = *finished(id, 0);
      const MoveMeasurement& m = e.measurement;
      if (e.result != MoveResult::kCompleted) {
        ++w.skipped;
        std::printf("  %-16s %-15s %4.1f rad: %s (%s), not compared\n",
                    std::string(profiles::to_string(c.kind)).c_str(), c.timing.c_str(), theta,
                    std::string(to_string(e.result)).c_str(), std::string(to_string(e.reason)).c_str());
        continue;
      }
      // The record's intervals end at the sample the finishing cycle took, sent a cycle before.
      const std::size_t finish_tick = event_ticks[static_cast<std::size_t>(&e - events.data())];
      ASSERT_GE(finish_tick, m.intervals + 1U);
      const vdrive::MotorEnergy& a = truth_at[finish_tick - 1 - m.intervals];
      const vdrive::MotorEnergy& b = truth_at[finish_tick - 1];
      const double copper = b.copper_j - a.copper_j, mech = b.mechanical_j - a.mechanical_j;
      const double elec = b.electrical_j - a.electrical_j, noregen = b.electrical_noregen_j - a.electrical_noregen_j;
      // The 1 % holds for moves the drive executes within its rating: at its current limit the
      // drive clips a current the samples do not see (the bound still holds there).
      const bool saturated = saturated_at[finish_tick - 1] > saturated_at[finish_tick - 1 - m.intervals];
      w.saturated += saturated;
      // ... and for moves the SYNC resolves: a drive interpolates over about four setpoints, so a
      // phase of fewer than five periods becomes a different motion, with currents inside a
      // period that no sample shows (only the paper's AS-curve timing B, 12 rad in 0.3 s).
      const bool unresolved = shortest_phase_s(plan.profile) < 5.0 * period_ms * 1e-3;
      w.unresolved += unresolved && !saturated;
      const bool large = m.peak_current_a >= 0.1 * rated_a && !saturated && !unresolved;
      // The record covers the whole move: the drive is at rest when it ends (it interpolates a
      // period or two behind the setpoints, so ending at the target position is not enough).
      // (1e-7 J: the servo's own jitter at rest, 0.05 rad/s.)
      EXPECT_LE(kinetic_at[finish_tick - 1], 1e-3 * copper + 1e-7) << "the record ended before the drive stopped";
      const double tol = 0.01;
      // Electrical energy nets the load's work against the copper loss and can be near zero (a
      // load lowered): its error is taken against the larger of itself and the copper loss.
      const double elec_scale = std::max(std::abs(elec), copper);
      std::printf(
          "  %-16s %-15s %4.1f rad peak %.2f A: copper %+.3f %% (±%.3f), mech %+.3f %% of copper (±%.3f), "
          "elec %+.3f %% (±%.3f), noregen %+.3f %% (±%.3f)\n",
          std::string(profiles::to_string(c.kind)).c_str(), c.timing.c_str(), theta, m.peak_current_a,
          (m.copper_j / copper - 1) * 100, m.copper_uncertainty_j / copper * 100,
          (m.mechanical_j - mech) / copper * 100, m.mechanical_uncertainty_j / copper * 100,
          (m.electrical_j / elec - 1) * 100, m.electrical_uncertainty_j / std::abs(elec) * 100,
          (m.electrical_noregen_j / noregen - 1) * 100, m.electrical_noregen_uncertainty_j / noregen * 100);
      if (large) {
        ++w.checked;
        w.copper = std::max(w.copper, std::abs(m.copper_j / copper - 1));
        w.mechanical = std::max(w.mechanical, std::abs(m.mechanical_j - mech) / copper);
        w.electrical = std::max(w.electrical, std::abs(m.electrical_j - elec) / elec_scale);
        w.noregen = std::max(w.noregen, std::abs(m.electrical_noregen_j / noregen - 1));
        const std::string what =
            std::string(profiles::to_string(c.kind)) + " " + c.timing + " " + std::to_string(theta);
        if (mean) {  // with 0x6078 alone the figures carry the bound of what the samples miss
          EXPECT_NEAR(m.copper_j, copper, tol * copper) << what;
          EXPECT_NEAR(m.mechanical_j, mech, 0.01 * copper) << what;
          EXPECT_NEAR(m.electrical_j, elec, tol * elec_scale) << what;
          EXPECT_NEAR(m.electrical_noregen_j, noregen, tol * noregen) << what;
        }
      } else {
        ++w.small;
      }
      const std::string what = std::string(profiles::to_string(c.kind)) + " " + c.timing + " " + std::to_string(theta);
      EXPECT_LE(std::abs(m.copper_j - copper), m.copper_uncertainty_j) << what;
      EXPECT_LE(std::abs(m.mechanical_j - mech), m.mechanical_uncertainty_j) << what;
      EXPECT_LE(std::abs(m.electrical_j - elec), m.electrical_uncertainty_j) << what;
      EXPECT_LE(std::abs(m.electrical_noregen_j - noregen), m.electrical_noregen_uncertainty_j) << what;
    }
  }
  std::printf(
      "%s %s SYNC %d ms %s: %d moves compared at >= 10 %% rated, %d small, %d at the current limit, %d with a phase "
      "under 5 periods, %d not completed; worst copper %.3f %%, "
      "mechanical %.3f %% of copper, electrical %.3f %%, without regeneration %.3f %%\n",
      mode == drives::StreamMode::kCsp ? "CSP" : "CSV", name(load), period_ms,
      mean ? "with the mean current" : "with 0x6078 alone", w.checked, w.small, w.saturated, w.unresolved, w.skipped,
      w.copper * 100, w.mechanical * 100, w.electrical * 100, w.noregen * 100);
  // Every move completed, and the 1 % was checked on most of them: a run in which every move
  // faulted, or none was large enough, checks nothing and must not pass.
  EXPECT_EQ(w.skipped, 0);
  EXPECT_GE(w.checked, 13);
}

// Issue 15: on a drive with strong viscous friction (b·T/J >= 2) the friction-aware `optimal`
// (J·α + b·ω in its shape) costs less copper than the frictionless optimum, as the emulator
// measures it, by the margin the model predicts (within 1 % of the energy).
class FrictionAwareOptimum : public testing::CycleTest {
 protected:
  std::vector<vdrive::MotorEnergy> truth_at;
  static constexpr double kViscous = 1e-3;  // N·m·s/rad on J = 1e-4 kg·m²: b/J = 10 /s

  void SetUp() override {
    kPeriod = 1ms;
    use_current_mean = true;
    customise_drive = [](vdrive::VirtualDriveConfig& vc) {
      vc.motor.current_limit_a = 3.0 * vc.rated_current_a;
      vc.motor.viscous_nm_s_rad = kViscous;
    };
    customise_axis = [](AxisSetup& a) { a.current_delay_s = 0.5 / 16000.0; };
    before_drives = [this] { truth_at.push_back(nodes[0].drive->motor().energy()); };
  }

  // The drive's own copper and electrical energy over the move's record.
  std::pair<double, double> measure(const profiles::Profile& p) {
    const std::uint32_t id = move(1, {p});
    const bool done = run_until([&] { return finished(id, 0) != nullptr; },
                                std::chrono::milliseconds(static_cast<int>(p.duration() * 1000) + 2000));
    EXPECT_TRUE(done);
    if (!done) return {0.0, 0.0};
    run_until([] { return false; }, 20ms);
    const Event& e = *finished(id, 0);
    EXPECT_EQ(e.result, MoveResult::kCompleted);
    const std::size_t tick = event_ticks[static_cast<std::size_t>(&e - events.data())];
    const vdrive::MotorEnergy& a = truth_at[tick - 1 - e.measurement.intervals];
    const vdrive::MotorEnergy& b = truth_at[tick - 1];
    return {b.copper_j - a.copper_j, b.electrical_j - a.electrical_j};
  }
};

TEST_F(FrictionAwareOptimum, measures_below_the_frictionless_optimum_by_the_predicted_margin) {
  start({drives::StreamMode::kCsp});
  run_until([] { return false; }, 200ms);
  profiles::Motor motor = emulated_motor();
  motor.viscous_nm_s_rad = kViscous;
  struct Case {
    double theta, duration;
    profiles::Limits limits;
  };
  const double none = profiles::Limits::kNone;
  double sign = 1.0;
  for (const Case& c : {Case{12.0, 0.4, {}}, Case{6.0, 0.2, {}}, Case{20.0, 1.0, {}}, Case{20.0, 2.0, {}},
                        Case{12.0, 0.5, {40.0, none, none}}, Case{12.0, 0.5, {none, 400.0, 20000.0}}}) {
    const profiles::Plan plain = profiles::plan_move(profiles::Kind::kOptimal, sign * c.theta, c.duration, c.limits);
    const profiles::Plan aware =
        profiles::plan_move(profiles::Kind::kOptimal, sign * c.theta, c.duration, c.limits, motor);
    sign = -sign;
    ASSERT_EQ(aware.notes & profiles::Plan::kViscousNotInShape, 0U);
    const double predicted_plain = profiles::energy(plain.profile, motor).copper_j;
    const double predicted_aware = profiles::energy(aware.profile, motor).copper_j;
    const auto [plain_j, plain_elec_j] = measure(plain.profile);
    const auto [aware_j, aware_elec_j] = measure(aware.profile);
    const double predicted = predicted_plain - predicted_aware, measured = plain_j - aware_j;
    std::printf(
        "  %4.1f rad in %.1f s (bT/J %.0f): copper %.5f -> %.5f J measured (saved %.2f %%), predicted "
        "%.5f -> %.5f J (%.2f %%); electrical %.5f -> %.5f J\n",
        c.theta, c.duration, kViscous * c.duration / motor.inertia_kg_m2, plain_j, aware_j, measured / plain_j * 100,
        predicted_plain, predicted_aware, predicted / predicted_plain * 100, plain_elec_j, aware_elec_j);
    EXPECT_GE(kViscous * c.duration / motor.inertia_kg_m2, 2.0);
    EXPECT_GT(predicted, 0.0);
    EXPECT_LT(aware_j, plain_j);
    EXPECT_NEAR(measured, predicted, 0.01 * plain_j);
    EXPECT_NEAR(aware_j, predicted_aware, 0.01 * predicted_aware);  // the model the shape rests on holds
  }
}

// A drive that answers late (a starved emulator, a USB adapter batching frames): every fifth SYNC's
// answer comes only after the next SYNC, just before that one's own. Each answer is still one
// period of the drive's energy (a late answer is not a gap the next one covers): the copper and
// electrical energy measured match the same moves answered on time, and the drive's truth.
class LateAnswers : public testing::CycleTest {
 protected:
  std::vector<vdrive::MotorEnergy> truth_at;
  std::vector<canopen::Frame> held;
  bool late = false, holding = false;
  std::size_t delayed = 0;

  void SetUp() override {
    use_current_mean = true;
    customise_drive = [](vdrive::VirtualDriveConfig& vc) { vc.motor.current_limit_a = 3.0 * vc.rated_current_a; };
    customise_axis = [](AxisSetup& a) { a.current_delay_s = 0.5 / 16000.0; };
    drop_from_drive = [this](const canopen::Frame& f) {
      const bool tpdo = f.id() >= 0x180 && f.id() < 0x500;
      if (!holding || !tpdo) return false;
      held.push_back(f);
      ++delayed;
      return true;
    };
    before_drives = [this] {
      truth_at.push_back(nodes[0].drive->motor().energy());
      for (const canopen::Frame& f : held) EXPECT_FALSE(nodes[0].bus->send(f));  // late, in their order
      held.clear();
      holding = late && ticks % 5 == 0;
    };
  }
  // Copper and electrical energy, measured and true, of a move from the command to 20 ms after its end.
  std::array<double, 4> measure(const profiles::Profile& p) {
    const std::size_t from = truth_at.size();
    const std::uint32_t id = move(1, {p});
    const bool done = run_until([&] { return finished(id, 0) != nullptr; },
                                std::chrono::milliseconds(static_cast<int>(p.duration() * 1000) + 2000));
    EXPECT_TRUE(done);
    if (!done) return {};
    run_until([] { return false; }, 20ms);
    const Event& e = *finished(id, 0);
    EXPECT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
    EXPECT_EQ(e.measurement.feedback_faults, 0U);
    const vdrive::MotorEnergy& a = truth_at[from];
    const vdrive::MotorEnergy& b = truth_at.back();
    return {e.measurement.copper_j, b.copper_j - a.copper_j, e.measurement.electrical_j,
            b.electrical_j - a.electrical_j};
  }
};

TEST_F(LateAnswers, each_late_answer_is_one_period_of_energy) {
  start({drives::StreamMode::kCsp});
  run_until([] { return false; }, 200ms);
  const profiles::Motor motor = emulated_motor();
  double sign = 1.0;
  for (profiles::Kind kind : {profiles::Kind::kParabolic, profiles::Kind::kSCurve, profiles::Kind::kOptimal}) {
    const profiles::Plan plan = profiles::plan_move(kind, 12.0, 0.3, {}, motor);
    const profiles::Plan back = profiles::plan_move(kind, -12.0, 0.3, {}, motor);
    late = false;
    const auto on_time = measure(sign > 0 ? plan.profile : back.profile);
    late = true;
    const std::size_t before = delayed;
    const auto late_j = measure(sign > 0 ? back.profile : plan.profile);
    late = false;
    sign = -sign;
    std::printf("  %-10s copper on time %.5f J (truth %.5f), late %.5f J (truth %.5f), %zu answers late\n",
                std::string(profiles::to_string(kind)).c_str(), on_time[0], on_time[1], late_j[0], late_j[1],
                delayed - before);
    EXPECT_GT(delayed - before, 20U);
    EXPECT_NEAR(late_j[0], late_j[1], 0.01 * late_j[1]) << profiles::to_string(kind);
    EXPECT_NEAR(late_j[2], late_j[3], 0.01 * late_j[1]) << profiles::to_string(kind);
    EXPECT_NEAR(late_j[0], on_time[0], 0.01 * on_time[0]) << profiles::to_string(kind);
  }
}

INSTANTIATE_TEST_SUITE_P(Matrix, EnergyTruth,
                         ::testing::Combine(::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv),
                                            ::testing::Values(Load::kNone, Load::kFriction, Load::kGravity),
                                            ::testing::Values(1, 2, 4), ::testing::Bool()),
                         [](const auto& p) {
                           return std::string(std::get<0>(p.param) == drives::StreamMode::kCsp ? "csp_" : "csv_") +
                                  name(std::get<1>(p.param)) + "_" + std::to_string(std::get<2>(p.param)) + "ms" +
                                  (std::get<3>(p.param) ? "_mean" : "_samples");
                         });

}  // namespace
}  // namespace joule::daemon
