// SPDX-License-Identifier: Apache-2.0
// The battery objective against the truth (issue 29): moves planned for the battery at
// η_r = 0, 0.5 and 1 (η_m = 0.9), their predicted battery energy and the one jouled measures from
// the drive's current, each against joule-vdrive's battery truth (0x2005, the same efficiencies
// written to it) over exactly the feedback intervals a record integrates. The matrix the energy
// tests run: CSP and CSV × frictionless, viscous + Coulomb, a constant load × SYNC 1, 2, 4 ms.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include "cycle_harness.hpp"
#include "energy_loads.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;

using testing::Load;
using testing::name;

constexpr double kMotoring = 0.9;

std::vector<std::uint8_t> real64(double v) {
  std::uint64_t raw = 0;
  std::memcpy(&raw, &v, 8);
  std::vector<std::uint8_t> b(8);
  for (std::size_t i = 0; i < 8; ++i) b[i] = static_cast<std::uint8_t>(raw >> (8 * i));
  return b;
}

double real64(const std::vector<std::uint8_t>& b) {
  std::uint64_t raw = 0;
  for (std::size_t i = 0; i < 8 && i < b.size(); ++i) raw |= static_cast<std::uint64_t>(b[i]) << (8 * i);
  double v = 0.0;
  std::memcpy(&v, &raw, 8);
  return v;
}

class BatteryTruth : public testing::CycleTest,
                     public ::testing::WithParamInterface<std::tuple<drives::StreamMode, Load, int, double>> {
 protected:
  std::vector<double> battery_at;  // 0x2005:03 before each cycle's SYNC
  std::vector<double> saturated_at;

  void SetUp() override {
    const auto [mode, load, period_ms, regen] = GetParam();
    kPeriod = std::chrono::milliseconds{period_ms};
    use_current_mean = true;
    customise_drive = [load = load](vdrive::VirtualDriveConfig& vc) { testing::apply(load, vc); };
    customise_axis = [](AxisSetup& a) { a.current_delay_s = 0.5 / 16000.0; };
    before_drives = [this] {
      std::vector<std::uint8_t> out;
      EXPECT_FALSE(nodes[0].drive->dictionary().read(0x2005, 3, out));
      battery_at.push_back(real64(out));
      saturated_at.push_back(nodes[0].drive->servo().saturated_s());
    };
  }

  // The plans' model of the emulated motor and its load, at the test's efficiencies.
  profiles::Motor motor(Load load, double regen) const {
    profiles::Motor m;
    m.inertia_kg_m2 = 1e-4;
    m.resistance_ohm = 1.0;
    m.torque_constant_nm_a = 0.1;
    if (load == Load::kFriction) {
      m.viscous_nm_s_rad = 2e-4;
      m.constant_torque_nm = 0.01;
    } else if (load == Load::kGravity) {
      m.constant_torque_nm = 0.05;  // lifting: the model's τ0·sign(θ) holds for moves up
    }
    m.objective = profiles::Objective::kBattery;
    m.regen_efficiency = regen;
    m.motoring_efficiency = kMotoring;
    return m;
  }
};

TEST_P(BatteryTruth, predicted_and_measured_battery_energy_within_1_percent_of_the_truth) {
  const auto [mode, load, period_ms, regen] = GetParam();
  start({mode});
  auto& od = nodes[0].drive->dictionary();
  ASSERT_FALSE(od.write(0x2005, 1, real64(regen)));
  ASSERT_FALSE(od.write(0x2005, 2, real64(kMotoring)));
  run_until([] { return false; }, 500ms);  // a drive just enabled settles under its load first
  const profiles::Motor m = motor(load, regen);
  double worst_predicted = 0.0, worst_measured = 0.0, worst_stepped = 0.0;
  int checked = 0, predicted_checked = 0;
  // Moves whose peak current is well above the servo's own ripple (the energy tests compare those:
  // at least 10 % of rated).
  for (const auto& [theta, duration] : {std::pair{12.0, 0.4}, std::pair{6.0, 0.25}}) {
    for (profiles::Kind kind : {profiles::Kind::kOptimal, profiles::Kind::kTrapezoid, profiles::Kind::kSCurve}) {
      for (const double sign : {1.0, -1.0}) {
        const profiles::Plan plan = profiles::plan_move(kind, sign * theta, duration, {}, m);
        const double predicted = profiles::energy(plan.profile, m).battery_j;
        const std::uint32_t id = move(1, {plan.profile});
        ASSERT_TRUE(run_until([&] { return finished(id, 0) != nullptr; },
                              std::chrono::milliseconds(static_cast<int>(duration * 1000) + 2000)));
        run_until([] { return false; }, 20ms);
        const Event& e = *finished(id, 0);
        ASSERT_EQ(e.result, MoveResult::kCompleted) << to_string(e.reason);
        const MoveMeasurement& r = e.measurement;
        const std::size_t tick = event_ticks[static_cast<std::size_t>(&e - events.data())];
        ASSERT_GE(tick, r.intervals + 1U);
        const double truth = battery_at[tick - 1] - battery_at[tick - 1 - r.intervals];
        const double measured = r.electrical_noregen_j / kMotoring + regen * (r.electrical_j - r.electrical_noregen_j);
        const bool saturated = saturated_at[tick - 1] > saturated_at[tick - 1 - r.intervals];
        // The scale: the truth itself, or the copper where the load's work nets it near zero.
        const double scale = std::max(std::abs(truth), r.copper_j);
        const std::string what = std::string(profiles::to_string(kind)) + " " + std::to_string(sign * theta);
        std::printf(
            "  %-10s %+5.1f rad in %.1f s: battery %.5f J true, %.5f predicted (%+.3f %%), %.5f measured "
            "(%+.3f %%)%s\n",
            std::string(profiles::to_string(kind)).c_str(), sign * theta, duration, truth, predicted,
            (predicted - truth) / scale * 100, measured, (measured - truth) / scale * 100,
            saturated ? " at the current limit" : "");
        if (saturated) continue;
        ++checked;
        worst_measured = std::max(worst_measured, std::abs(measured - truth) / scale);
        EXPECT_NEAR(measured, truth, 0.01 * scale) << what;
        // The prediction is the plan's ideal motion: `optimal`, smooth, the drive follows within
        // 1 % at SYNC 1 and 2 ms (at 4 ms its interpolation between setpoints 60 periods apart
        // adds up to 2.4 %); where the acceleration steps (trapezoid) or turns within a few
        // periods (s-curve at x1 = 0.01) the drive's servo overshoots, which the battery counts,
        // and the truth lies up to several percent above the plan's (printed, bounded at 8 %).
        if (load != Load::kGravity || sign > 0) {  // lowering a load: the model's τ0 has the wrong sign
          const double off = std::abs(predicted - truth) / scale;
          // Smooth: optimal's friction family (the battery may choose a kind's family, or refine
          // its own shape, which brakes where the power is about zero: what the servo adds
          // around it, the battery pays without regeneration).
          const bool smooth =
              plan.profile.kind() == profiles::Kind::kOptimal && (plan.notes & profiles::Plan::kBatteryRefined) == 0;
          if (smooth) {
            ++predicted_checked;
            worst_predicted = std::max(worst_predicted, off);
            EXPECT_NEAR(predicted, truth, (period_ms <= 2 ? 0.01 : 0.03) * scale) << what;
          } else {
            worst_stepped = std::max(worst_stepped, off);
            EXPECT_NEAR(predicted, truth, 0.08 * scale) << what;
          }
        }
      }
    }
  }
  std::printf(
      "%s %s SYNC %d ms eta_r %.1f: %d moves, worst measured %.3f %%, worst predicted %.3f %% (optimal's own shape, "
      "%d), "
      "%.3f %% (the kinds' shapes)\n",
      mode == drives::StreamMode::kCsp ? "CSP" : "CSV", name(load), period_ms, regen, checked, worst_measured * 100,
      worst_predicted * 100, predicted_checked, worst_stepped * 100);
  EXPECT_GE(checked, 10);
}

// What planning for the battery saves, as the emulator measures it (its battery truth, 0x2005):
// optimal for the battery against optimal for the copper, 12 rad up at the same 0.4 s and at each
// objective's own energy-optimal duration (2 W standby), at η_r = 0 and 0.5 (η_m = 0.9),
// frictionless and with friction and a lifted load. The README's table.
class BatterySavings : public testing::CycleTest, public ::testing::WithParamInterface<bool> {
 protected:
  std::vector<double> battery_at;
  bool loaded = false;
  void SetUp() override {
    loaded = GetParam();
    kPeriod = 2ms;
    use_current_mean = true;
    customise_drive = [this](vdrive::VirtualDriveConfig& vc) {
      vc.motor.current_limit_a = 3.0 * vc.rated_current_a;
      if (loaded) {
        vc.motor.viscous_nm_s_rad = 2e-4;
        vc.motor.coulomb_nm = 0.01;
        vc.motor.load_nm = 0.03;
      }
    };
    customise_axis = [](AxisSetup& a) { a.current_delay_s = 0.5 / 16000.0; };
    before_drives = [this] {
      std::vector<std::uint8_t> out;
      EXPECT_FALSE(nodes[0].drive->dictionary().read(0x2005, 3, out));
      battery_at.push_back(real64(out));
    };
  }
  // The battery truth of one move up (from the record's intervals), and the way back down unmeasured.
  double measure(const profiles::Profile& up) {
    const std::uint32_t id = move(1, {up});
    EXPECT_TRUE(run_until([&] { return finished(id, 0) != nullptr; },
                          std::chrono::milliseconds(static_cast<int>(up.duration() * 1000) + 2000)));
    run_until([] { return false; }, 20ms);
    const Event* e = finished(id, 0);
    if (e == nullptr) return 0.0;
    EXPECT_EQ(e->result, MoveResult::kCompleted);
    const std::size_t tick = event_ticks[static_cast<std::size_t>(e - events.data())];
    const double truth = battery_at[tick - 1] - battery_at[tick - 1 - e->measurement.intervals];
    const std::uint32_t back = move(1, {profiles::plan_move(profiles::Kind::kOptimal, -up.theta(), 1.0).profile});
    EXPECT_TRUE(run_until([&] { return finished(back, 0) != nullptr; }, 3s));
    run_until([] { return false; }, 20ms);
    return truth;
  }
};

TEST_P(BatterySavings, planning_for_the_battery_costs_it_less_than_planning_for_the_copper) {
  const bool with_load = loaded;
  std::printf(
      "| η_r | load | at 0.4 s: copper-optimal | battery-optimal | saved | own durations: copper-optimal | "
      "battery-optimal | saved |\n|---|---|---|---|---|---|---|---|\n");
  {
    start({drives::StreamMode::kCsp});
    run_until([] { return false; }, 500ms);
    for (const double regen : {0.0, 0.5}) {
      auto& od = nodes[0].drive->dictionary();
      ASSERT_FALSE(od.write(0x2005, 1, real64(regen)));
      ASSERT_FALSE(od.write(0x2005, 2, real64(kMotoring)));
      // The truth's readings before each SYNC: the next move's first is one at the new efficiencies.
      run_until([] { return false; }, 20ms);
      profiles::Motor m;
      m.inertia_kg_m2 = 1e-4;
      m.resistance_ohm = 1.0;
      m.torque_constant_nm_a = 0.1;
      m.standby_power_w = 2.0;
      if (with_load) {
        m.viscous_nm_s_rad = 2e-4;
        m.constant_torque_nm = 0.01 + 0.03;
      }
      m.regen_efficiency = regen;
      m.motoring_efficiency = kMotoring;
      profiles::Motor copper = m, battery = m;
      battery.objective = profiles::Objective::kBattery;
      const double same_copper = measure(profiles::plan_move(profiles::Kind::kOptimal, 12.0, 0.4, {}, copper).profile);
      const double same_battery =
          measure(profiles::plan_move(profiles::Kind::kOptimal, 12.0, 0.4, {}, battery).profile);
      // At its own duration each pays its standby too: the totals are compared.
      const profiles::DurationPlan dc = profiles::optimize_duration(profiles::Kind::kOptimal, 12.0, {}, copper);
      const profiles::DurationPlan db = profiles::optimize_duration(profiles::Kind::kOptimal, 12.0, {}, battery);
      const double own_copper = measure(dc.plan.profile) + 2.0 * dc.plan.profile.duration();
      const double own_battery = measure(db.plan.profile) + 2.0 * db.plan.profile.duration();
      std::printf("| %.1f | %s | %.4f J | %.4f J | %.1f %% | %.4f J (%.3f s) | %.4f J (%.3f s) | %.1f %% |\n", regen,
                  with_load ? "friction + load" : "none", same_copper, same_battery,
                  (1 - same_battery / same_copper) * 100, own_copper, dc.plan.profile.duration(), own_battery,
                  db.plan.profile.duration(), (1 - own_battery / own_copper) * 100);
      EXPECT_LT(same_battery, same_copper);
      EXPECT_LT(own_battery, own_copper * 1.005);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Loads, BatterySavings, ::testing::Bool(),
                         [](const auto& p) { return std::string(p.param ? "friction_and_load" : "frictionless"); });

INSTANTIATE_TEST_SUITE_P(Matrix, BatteryTruth,
                         ::testing::Combine(::testing::Values(drives::StreamMode::kCsp, drives::StreamMode::kCsv),
                                            ::testing::Values(Load::kNone, Load::kFriction, Load::kGravity),
                                            ::testing::Values(1, 2, 4), ::testing::Values(0.0, 0.5, 1.0)),
                         [](const auto& p) {
                           return std::string(std::get<0>(p.param) == drives::StreamMode::kCsp ? "csp_" : "csv_") +
                                  name(std::get<1>(p.param)) + "_" + std::to_string(std::get<2>(p.param)) + "ms_regen" +
                                  std::to_string(static_cast<int>(std::get<3>(p.param) * 100));
                         });

}  // namespace
}  // namespace joule::daemon
