// SPDX-License-Identifier: Apache-2.0
// jouled's configuration: the shipped examples, every kind of mistake with its file:line:column,
// the EDS check, and the bus load.
#include "joule/config/config.hpp"

#include "eds_without.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <regex>

#include <fstream>

namespace joule::config {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;

std::string error_of(const std::string& yaml) {
  try {
    parse(yaml, "jouled.yaml", JOULE_SOURCE_DIR "/config");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(accepted)";
}

const std::string kAxis = R"(axes:
  - name: lift
    node: 2
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}
)";

TEST(Config, the_shipped_examples_load) {
  // A mobile manipulator: two wheels on can0, the arm's vertical lift on can1.
  const Config real = load(JOULE_SOURCE_DIR "/config/joule.yaml");
  ASSERT_EQ(real.buses.size(), 2U);
  EXPECT_EQ(real.buses[0].interface, "can0");
  EXPECT_EQ(real.buses[1].interface, "can1");
  EXPECT_EQ(real.buses[1].name, "arm");
  EXPECT_EQ(real.buses[0].sync_period, 5ms);
  EXPECT_EQ(real.buses[1].sync_period, 5ms);  // the same: moves over both start in the same cycle
  EXPECT_TRUE(real.stop_all_on_fault);
  ASSERT_EQ(real.axes.size(), 3U);
  EXPECT_EQ(real.axes_on(0), (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(real.axes[0].mode, drives::StreamMode::kCsv);
  EXPECT_EQ(real.axes[1].profile, profiles::Kind::kSCurve);
  const AxisConfig& lift = real.axes[2];
  EXPECT_EQ(lift.name, "lift");
  EXPECT_EQ(lift.bus, 1U);
  EXPECT_EQ(lift.node, real.axes[0].node);  // node 2 on each bus
  EXPECT_EQ(lift.mode, drives::StreamMode::kCsp);
  EXPECT_DOUBLE_EQ(lift.motor.model.gear_ratio, 50);
  EXPECT_DOUBLE_EQ(lift.limits.motion.jerk, 20.0);
  EXPECT_GT(lift.motor.model.constant_torque_nm, 0.0);  // its load
  EXPECT_EQ(lift.brake.control, BrakeConfig::Control::kDrive);
  EXPECT_EQ(lift.quick_stop.option_code, 6);
  ASSERT_TRUE(lift.homing.has_value());
  EXPECT_TRUE(lift.homing->on_start);
  EXPECT_TRUE(lift.needs_homing());
  EXPECT_EQ(real.control.mode, 0660U);
  EXPECT_EQ(real.realtime.cpu, 1);
  EXPECT_TRUE(real.warnings.empty());
  const Config demo = load(JOULE_SOURCE_DIR "/config/demo.yaml");
  EXPECT_EQ(demo.buses[0].interface, "vcan0");
  EXPECT_THAT(demo.axes[0].eds, HasSubstr("drives/joule-vdrive.eds"));  // checked against the vdrive's EDS
  // The quick start's: the example robot on simulated buses, its socket the user's own.
  const Config sim = load(JOULE_SOURCE_DIR "/config/sim.yaml");
  ASSERT_EQ(sim.buses.size(), 2U);
  for (const auto& b : sim.buses) EXPECT_TRUE(b.simulated()) << b.name;
  ASSERT_EQ(sim.axes.size(), real.axes.size());
  for (std::size_t i = 0; i < sim.axes.size(); ++i) EXPECT_EQ(sim.axes[i].name, real.axes[i].name);
  EXPECT_EQ(sim.control.group, "");
  EXPECT_TRUE(sim.warnings.empty());
}

TEST(Config, a_typo_is_refused_with_its_line_column_and_the_keys_expected) {
  EXPECT_THAT(error_of(kAxis + "bus:\n  bitrat: 500000\n"),
              HasSubstr("jouled.yaml:6:3: unknown key 'bitrat' in bus (expected one of: bitrate, boot_timeout_ms"));
  EXPECT_THAT(error_of(R"(axes:
  - name: lift
    node: 2
    motr: {}
)"),
              HasSubstr("jouled.yaml:4:5: unknown key 'motr' in an axis"));
  EXPECT_THAT(error_of(kAxis + "realtime: {priorty: 3}\n"), HasSubstr("unknown key 'priorty' in realtime"));
}

TEST(Config, a_file_that_cannot_be_read_is_named_with_the_reason) {
  try {
    (void)load("/nonexistent/joule.yaml");
    FAIL() << "no such file";
  } catch (const ConfigError& e) {
    EXPECT_THAT(e.what(), HasSubstr("'/nonexistent/joule.yaml': No such file or directory"));
  }
}

TEST(Config, wrong_values_name_the_key_and_what_was_expected) {
  EXPECT_THAT(error_of(kAxis + "bus: {bitrate: 300000}\n"), HasSubstr("not a CiA 301 bit rate"));
  EXPECT_THAT(error_of(kAxis + "bus: {bitrate: 2M}\n"), HasSubstr("bus.bitrate = 2M is not a CiA 301 bit rate"));
  EXPECT_THAT(error_of(kAxis + "bus: {bitrate: fast}\n"), HasSubstr("bus.bitrate = fast is not a CiA 301 bit rate"));
  EXPECT_EQ(parse(kAxis + "bus: {bitrate: 1M}\n").buses[0].bitrate, 1000000U);
  EXPECT_EQ(parse(kAxis + "bus: {bitrate: 500k}\n").buses[0].bitrate, 500000U);
  EXPECT_EQ(parse(kAxis + "bus: {bitrate: 125K}\n").buses[0].bitrate, 125000U);
  EXPECT_EQ(parse(kAxis + "bus: {bitrate: 250000}\n").buses[0].bitrate, 250000U);
  EXPECT_THAT(error_of(kAxis + "bus: {sync_period_ms: 0.002}\n"),
              HasSubstr("bus.sync_period_ms = 0.002 ms is outside 0.25..1000 ms"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 2, motor: {torque_constant: 0.1}, limits: {jerk: -400}}
)"),
              HasSubstr("limits.jerk = -400 rad/s³"));
  EXPECT_THAT(error_of(kAxis + "bus: {sync_period_ms: fast}\n"),
              HasSubstr("bus.sync_period_ms: expected a number, got 'fast'"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 200, motor: {torque_constant: 0.1}}
)"),
              HasSubstr("jouled.yaml:2:21: node = 200 is outside 1..127"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 2, mode: cst, motor: {torque_constant: 0.1}}
)"),
              HasSubstr("mode = cst: expected csp, csv or pp"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 2, motor: {torque_constant: 0.1}}
  - {name: b, node: 2, motor: {torque_constant: 0.1}}
)"),
              HasSubstr("jouled.yaml:3:21: node 2 is used by two axes on bus 'can0': 'a' and 'b'"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 2, profile: spline, motor: {torque_constant: 0.1}}
)"),
              HasSubstr("profile = spline: expected parabolic"));
  EXPECT_THAT(error_of(R"(axes:
  - {name: a, node: 2, motor: {inertia: 1e-4}}
)"),
              HasSubstr("motor.torque_constant is required"));
  EXPECT_THAT(error_of(kAxis + "control: {mode: \"0999\"}\n"), HasSubstr("expected an octal mode"));
  EXPECT_THAT(error_of(kAxis + "log: {trace_csv: maybe}\n"), HasSubstr("log.trace_csv: expected true or false"));
  EXPECT_THAT(error_of("axes: [\n"), HasSubstr("jouled.yaml:"));
  EXPECT_THAT(error_of("bus: {}\n"), HasSubstr("axes: expected a list"));
}

TEST(Config, metrics_take_an_absolute_prom_file_and_a_bounded_period) {
  const Config c =
      parse(kAxis + "metrics: {textfile: /var/lib/prometheus/node-exporter/joule.prom, period_ms: 5000}\n");
  EXPECT_EQ(c.metrics.textfile, "/var/lib/prometheus/node-exporter/joule.prom");
  EXPECT_EQ(c.metrics.period, 5000ms);
  EXPECT_EQ(parse(kAxis).metrics.textfile, "");
  EXPECT_THAT(error_of(kAxis + "metrics: {textfile: joule.prom}\n"),
              HasSubstr("expected an absolute path ending in .prom"));
  EXPECT_THAT(error_of(kAxis + "metrics: {textfile: /tmp/joule.txt}\n"), HasSubstr("ending in .prom"));
  EXPECT_THAT(error_of(kAxis + "metrics: {period_ms: 1000}\n"), HasSubstr("metrics: textfile is required"));
  EXPECT_THAT(error_of(kAxis + "metrics: {textfile: /tmp/j.prom, period_ms: 10}\n"),
              HasSubstr("metrics.period_ms = 10 ms is outside 100..3.6e+06 ms"));
  EXPECT_THAT(error_of(kAxis + "metrics: {textfile: /tmp/j.prom, port: 9100}\n"), HasSubstr("port"));
}

TEST(Config, a_brake_and_the_quick_stop_are_read_and_checked) {
  const Config c = parse(kAxis +
                         "    brake: {control: jouled, engage_delay_ms: 150}\n"
                         "    quick_stop: {deceleration: 20, option_code: 6}\n");
  EXPECT_EQ(c.axes[0].brake.control, BrakeConfig::Control::kJouled);
  EXPECT_EQ(c.axes[0].brake.engage_delay, 150ms);
  EXPECT_EQ(c.axes[0].brake.release_delay, 100ms);
  EXPECT_EQ(c.axes[0].quick_stop.deceleration_rad_s2, 20.0);
  EXPECT_EQ(c.axes[0].quick_stop.option_code, 6);
  EXPECT_EQ(parse(kAxis).axes[0].brake.control, BrakeConfig::Control::kNone);
  EXPECT_FALSE(parse(kAxis).axes[0].quick_stop.option_code);
  EXPECT_THAT(error_of(kAxis + "    brake: {engage_delay_ms: 10}\n"), HasSubstr("brake: control is required"));
  EXPECT_THAT(error_of(kAxis + "    brake: {control: plc}\n"), HasSubstr("expected drive or jouled"));
  EXPECT_THAT(error_of(kAxis + "    brake: {control: drive, engage_delay_ms: 20000}\n"), HasSubstr("engage_delay_ms"));
  EXPECT_THAT(error_of(kAxis + "    quick_stop: {option_code: 9}\n"), HasSubstr("quick_stop.option_code = 9"));
  EXPECT_THAT(error_of(kAxis + "    quick_stop: {deceleration: 0}\n"), HasSubstr("quick_stop.deceleration"));
}

TEST(Config, homing_is_read_checked_against_the_limits_and_makes_an_incremental_axis_wait) {
  const Config c = parse(kAxis +
                         "    limits: {velocity: 10, acceleration: 200}\n"
                         "    homing: {method: 1, speed_search: 5, speed_zero: 0.5, acceleration: 50, offset: -0.2, "
                         "timeout_ms: 20000, on_start: true}\n");
  ASSERT_TRUE(c.axes[0].homing);
  const HomingConfig& h = *c.axes[0].homing;
  EXPECT_EQ(h.method, 1);
  EXPECT_EQ(h.speed_search_rad_s, 5.0);
  EXPECT_EQ(h.speed_zero_rad_s, 0.5);
  EXPECT_EQ(h.acceleration_rad_s2, 50.0);
  EXPECT_EQ(h.offset_rad, -0.2);
  EXPECT_EQ(h.timeout, 20000ms);
  EXPECT_TRUE(h.on_start);
  EXPECT_TRUE(c.axes[0].needs_homing());
  EXPECT_FALSE(parse(kAxis).axes[0].needs_homing());
  // Homing on an absolute encoder is allowed, and not required before moves.
  EXPECT_FALSE(parse(kAxis + "    encoder_type: absolute\n    homing: {method: 37}\n").axes[0].needs_homing());
  EXPECT_THAT(error_of(kAxis + "    homing: {speed_search: 1}\n"), HasSubstr("homing: method is required"));
  EXPECT_THAT(error_of(kAxis + "    homing: {method: 15}\n"),
              HasSubstr("homing.method = 15: expected a CiA 402 method"));
  EXPECT_THAT(error_of(kAxis + "    homing: {method: 19, speed_search: 1, acceleration: 10}\n"),
              HasSubstr("homing: speed_zero (rad/s at the axis) is required for method 19"));
  EXPECT_THAT(error_of(kAxis + "    limits: {velocity: 2}\n    homing: {method: 19, speed_search: 5, speed_zero: 1, "
                               "acceleration: 10}\n"),
              HasSubstr("homing.speed_search = 5 rad/s is above limits.velocity (2)"));
  EXPECT_THAT(error_of(kAxis + "    homing: {method: 37, timeout_ms: 10}\n"), HasSubstr("homing.timeout_ms"));
  EXPECT_THAT(error_of(kAxis + "    homing: {method: 37, speed: 1}\n"), HasSubstr("speed"));
  // With the EDS: what the drive offers for homing.
  const Config e = parse(kAxis + "    eds: ../drives/joule-vdrive.eds\n    homing: {method: 37}\n", "jouled.yaml",
                         JOULE_SOURCE_DIR "/config");
  std::string all;
  for (const auto& l : e.axes[0].eds_features) all += l + "\n";
  EXPECT_THAT(all, HasSubstr("homing: yes (mode 6 in 0x6502, 0x6098, 0x6099, 0x609A, 0x607C)"));
}

TEST(Config, the_mapping_is_checked_against_the_axis_eds) {
  EXPECT_EQ(error_of(kAxis + "    eds: ../drives/joule-vdrive.eds\n"), "(accepted)");
  EXPECT_THAT(error_of(kAxis + "    eds: ../tests/data/missing.eds\n"), HasSubstr("eds: cannot open EDS file"));
  EXPECT_EQ(error_of(kAxis + "    eds: ../tests/data/cia402_drive.eds\n"), "(accepted)");
  // A drive whose target position cannot be mapped cannot run CSP.
  const std::string eds = ::testing::TempDir() + "no_csp.eds";
  {
    std::ofstream f(eds);
    f << "[6040]\nParameterName=Controlword\nDataType=0x0006\nAccessType=rww\nPDOMapping=1\n"
         "[607A]\nParameterName=Target position\nDataType=0x0004\nAccessType=rw\nPDOMapping=0\n"
         "[6041]\nParameterName=Statusword\nDataType=0x0006\nAccessType=ro\nPDOMapping=1\n"
         "[6064]\nParameterName=Position actual value\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n"
         "[6077]\nParameterName=Torque actual value\nDataType=0x0003\nAccessType=ro\nPDOMapping=1\n"
         "[606C]\nParameterName=Velocity actual value\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n";
  }
  const std::string e = error_of(kAxis + "    eds: " + eds + "\n");
  EXPECT_THAT(e, HasSubstr("jouled.yaml:5:10: axis 'lift': mode csp does not fit"));
  // Every object that does not fit, not only the first, and what the drive offers.
  EXPECT_THAT(e, HasSubstr("0x607A:00 (Target position) is not PDO-mappable (mode csp)"));
  EXPECT_THAT(e, HasSubstr("0x60C2:01 does not exist in the EDS: jouled writes it (mode csp)"));
  EXPECT_THAT(e, HasSubstr("0x6060:00 does not exist in the EDS"));
  EXPECT_THAT(e, HasSubstr("what the drive offers:"));
  EXPECT_THAT(e, HasSubstr("no mode jouled runs (csp, csv, pp) fits this drive"));
}

// With an EDS, what the drive offers for each of jouled's features (for `jouled --check`): a
// drive with no 0x6075-0x6078 (as a widely used open-source mock drive is) is accepted, and its
// energy is said to be unmeasured.
TEST(Config, the_eds_lists_what_the_drive_offers) {
  const Config full = parse(kAxis + "    eds: ../drives/joule-vdrive.eds\n", "jouled.yaml", JOULE_SOURCE_DIR "/config");
  auto joined = [](const std::vector<std::string>& lines) {
    std::string all;
    for (const auto& l : lines) all += l + "\n";
    return all;
  };
  const std::string vdrive = joined(full.axes[0].eds_features);
  EXPECT_THAT(vdrive, HasSubstr("measured energy: yes (current actual value 0x6078)"));
  EXPECT_THAT(vdrive, HasSubstr("rated current 0x6075: yes"));
  EXPECT_THAT(vdrive, HasSubstr("master supervision: yes"));
  const std::string eds = ::testing::TempDir() + "mock.eds";
  {
    std::ofstream f(eds);
    f << "[1000]\nParameterName=Device type\nDataType=0x0007\nAccessType=ro\n"
         "[6040]\nParameterName=Controlword\nDataType=0x0006\nAccessType=rww\nPDOMapping=1\n"
         "[607A]\nParameterName=Target position\nDataType=0x0004\nAccessType=rww\nPDOMapping=1\n"
         "[6041]\nParameterName=Statusword\nDataType=0x0006\nAccessType=ro\nPDOMapping=1\n"
         "[6064]\nParameterName=Position actual value\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n"
         "[606C]\nParameterName=Velocity actual value\nDataType=0x0004\nAccessType=ro\nPDOMapping=1\n"
         "[6060]\nParameterName=Modes of operation\nDataType=0x0002\nAccessType=rw\n"
         "[60C2]\nParameterName=Interpolation time period\nObjectType=0x9\n"
         "[60C2sub1]\nParameterName=Value\nDataType=0x0005\nAccessType=rw\n"
         "[60C2sub2]\nParameterName=Index\nDataType=0x0002\nAccessType=rw\n";
  }
  const Config mock = parse(kAxis + "    eds: " + eds + "\n", "jouled.yaml", "");
  const std::string offers = joined(mock.axes[0].eds_features);
  EXPECT_THAT(offers, HasSubstr("measured energy: no (neither 0x6078 nor 0x6077: moves run, measured_* null)"));
  EXPECT_THAT(offers, HasSubstr("rated current 0x6075: no"));
  EXPECT_THAT(offers, HasSubstr("master supervision: no"));
  EXPECT_THAT(offers, HasSubstr("mode csp: no (no 0x6502: checked on the drive at start-up)"));
}

// The drive issue 30 names (an integrated actuator: PP and homing only, every PDO mapping const,
// no 0x60C2, 0x60FF, 0x606C, 0x6077 or 0x6078, 0x605A read-only): --check names every object a
// mode lacks, what the drive offers and the mode that works; in pp the drive's fixed RPDO3 and
// TPDO3 carry the cycle's objects and are used as they are.
TEST(Config, a_pp_only_drive_with_fixed_mappings_is_described_and_runs_in_pp_through_its_own_pdos) {
  const std::string eds = "    eds: ../tests/data/pp_actuator.eds\n";
  for (const char* mode : {"csp", "csv"}) {
    std::string yaml = kAxis + eds;
    yaml.replace(yaml.find("    motor:"), 0, std::string("    mode: ") + mode + "\n");
    const std::string e = error_of(yaml);
    EXPECT_THAT(e, HasSubstr(std::string("mode ") + mode + " does not fit")) << e;
    EXPECT_THAT(e, HasSubstr("does not offer cyclic synchronous")) << e;
    EXPECT_THAT(e, HasSubstr("0x60C2:01 does not exist in the EDS: jouled writes it")) << e;
    EXPECT_THAT(e, HasSubstr("0x60C2:02 does not exist")) << e;
    EXPECT_THAT(e, HasSubstr("modes offered: profile position (pp), homing (hm) (0x6502)")) << e;
    EXPECT_THAT(e, HasSubstr("homing methods: 33, 34, 37 (0x60E3)")) << e;
    EXPECT_THAT(e, HasSubstr("quick stop settings: yes (0x605A ro, default 2: quick_stop.option_code cannot be set"))
        << e;
    EXPECT_THAT(e, HasSubstr("PDO mappings: fixed RPDO1 = 0x6040:00; RPDO3 = 0x6040:00, 0x607A:00; TPDO1 = "
                             "0x6041:00; TPDO3 = 0x6041:00, 0x6064:00"))
        << e;
    EXPECT_THAT(e, HasSubstr("mode: pp would work")) << e;
    if (std::string(mode) == "csv") {
      EXPECT_THAT(e, HasSubstr("0x60FF:00 does not exist in the EDS")) << e;
      EXPECT_THAT(e, HasSubstr("RPDO1's mapping is fixed (0x6040:00)")) << e;
      EXPECT_THAT(e, HasSubstr("TPDO1's mapping is fixed (0x6041:00)")) << e;
      EXPECT_THAT(e, HasSubstr("none of the drive's fixed PDOs carries exactly controlword + target velocity")) << e;
    }
  }
  std::string yaml = kAxis + eds;
  yaml.replace(yaml.find("    motor:"), 0, "    mode: pp\n");
  const Config c = parse(yaml, "jouled.yaml", JOULE_SOURCE_DIR "/config");
  const drives::PdoLayout& l = c.axes[0].pdo_layout;
  EXPECT_TRUE(l.fixed);
  EXPECT_EQ(l.rpdo, 3U);
  EXPECT_EQ(l.tpdo, 3U);
  EXPECT_EQ(l.velocity_tpdo, 0U);
  EXPECT_EQ(l.current, drives::CurrentFeedback::kNone);
  std::string all;
  for (const auto& f : c.axes[0].eds_features) all += f + "\n";
  EXPECT_THAT(all, HasSubstr("PDOs jouled uses: the drive's fixed RPDO3 and TPDO3, the velocity from the position"));
  EXPECT_THAT(all, HasSubstr("modes jouled can run with it: pp"));
  // The drive's own identity comes from its EDS.
  EXPECT_EQ(c.axes[0].identity.vendor_id, 0x4D2U);
  // Without its RPDO3 the one fixed RPDO carries the controlword alone: pp takes the target by SDO;
  // csp cannot stream a target at all.
  const std::string cw_only = joule::testing::eds_without(JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds",
                                                          ::testing::TempDir() + "cw_only.eds", {"1402", "1602"});
  std::string cw_yaml = kAxis + "    eds: " + cw_only + "\n";
  cw_yaml.replace(cw_yaml.find("    motor:"), 0, "    mode: pp\n");
  const Config cw = parse(cw_yaml, "jouled.yaml", "");
  EXPECT_EQ(cw.axes[0].pdo_layout.rpdo, 1U);
  EXPECT_FALSE(cw.axes[0].pdo_layout.rpdo_target);
  std::string cw_all;
  for (const auto& f : cw.axes[0].eds_features) cw_all += f + "\n";
  EXPECT_THAT(cw_all, HasSubstr("the drive's fixed RPDO1 (the target by SDO) and TPDO3"));
  std::string csp_yaml = kAxis + "    eds: " + cw_only + "\n";
  EXPECT_THAT(error_of(csp_yaml),
              HasSubstr("RPDO1's mapping is fixed (0x6040:00): jouled maps 0x6040:00, 0x607A:00 there"));
  // jouled's own EDS: its mappings are free, jouled maps them.
  const Config v = parse(kAxis + "    eds: ../drives/joule-vdrive.eds\n", "jouled.yaml", JOULE_SOURCE_DIR "/config");
  EXPECT_FALSE(v.axes[0].pdo_layout.fixed);
  EXPECT_EQ(v.axes[0].pdo_layout, drives::PdoLayout{});
}

// Every object a mode needs, taken out of joule-vdrive's EDS one at a time: --check names it, and
// says which of the other modes still fit.
TEST(Config, an_eds_without_any_one_needed_object_names_it_and_the_modes_that_still_fit) {
  auto without = [](const std::string& index) {
    return joule::testing::eds_without(JOULE_SOURCE_DIR "/drives/joule-vdrive.eds",
                                       ::testing::TempDir() + "without_" + index + ".eds", {index});
  };
  struct Case {
    const char* index;
    const char* mode;
    const char* names;
    const char* still;  // the modes that still fit
  };
  const Case cases[] = {
      {"6040", "csp", "0x6040:00 does not exist", "no mode jouled runs"},
      {"6041", "pp", "0x6041:00 does not exist", "no mode jouled runs"},
      {"6064", "csv", "0x6064:00 does not exist", "no mode jouled runs"},
      {"607A", "csp", "0x607A:00 does not exist", "mode: csv would work"},
      {"607A", "pp", "0x607A:00 does not exist", "mode: csv would work"},
      {"60FF", "csv", "0x60FF:00 does not exist", "mode: csp or pp would work"},
      {"60C2", "csp", "0x60C2:01 does not exist in the EDS: jouled writes it", "mode: pp would work"},
      {"6060", "pp", "0x6060:00 does not exist in the EDS: jouled writes it", "no mode jouled runs"},
      {"6081", "pp", "0x6081:00 does not exist in the EDS: jouled writes it", "mode: csp or csv would work"},
      {"6083", "pp", "0x6083:00 does not exist", "mode: csp or csv would work"},
      {"6084", "pp", "0x6084:00 does not exist", "mode: csp or csv would work"},
  };
  for (const Case& c : cases) {
    std::string yaml = kAxis + "    eds: " + without(c.index) + "\n";
    yaml.replace(yaml.find("    motor:"), 0, std::string("    mode: ") + c.mode + "\n");
    const std::string e = error_of(yaml);
    EXPECT_THAT(e, HasSubstr(std::string("mode ") + c.mode + " does not fit")) << c.index << ": " << e;
    EXPECT_THAT(e, HasSubstr(c.names)) << c.index << " in " << c.mode << ": " << e;
    EXPECT_THAT(e, HasSubstr(c.still)) << c.index << " in " << c.mode << ": " << e;
  }
  // Without 0x606C every mode runs: the velocity is the position's change per period.
  const Config v = parse(kAxis + "    eds: " + without("606C") + "\n", "jouled.yaml", "");
  EXPECT_EQ(v.axes[0].pdo_layout.velocity_tpdo, 0U);
  EXPECT_FALSE(v.axes[0].pdo_layout.fixed);
  EXPECT_THAT(error_of(kAxis + "    eds: " + without("606C") + "\n    feedback: {current_mean: \"0x2010:00\"}\n"),
              HasSubstr("0x606C:00 does not exist"));
}

// mode pp: a trapezoid, or an S-curve on the drive's jerk-limited ramp where its EDS has a
// writable 0x6086 and profile jerk 0x60A4 (joule-vdrive's has four); the issue's actuator has
// neither, and its check says so. Kinds no PP drive runs, and a jerk limit on a trapezoid, are
// refused with what to do.
TEST(Config, a_pp_axis_runs_s_curves_where_its_eds_offers_a_profile_jerk) {
  auto pp = [](const std::string& extra, const std::string& eds) {
    std::string yaml = kAxis + "    eds: " + eds + "\n";
    yaml.replace(yaml.find("    motor:"), 0, "    mode: pp\n" + extra);
    return yaml;
  };
  const std::string vdrive = JOULE_SOURCE_DIR "/drives/joule-vdrive.eds";
  const std::string actuator = JOULE_SOURCE_DIR "/tests/data/pp_actuator.eds";
  const Config c = parse(pp("    profile: s-curve\n    limits: {jerk: 2000}\n", vdrive), "jouled.yaml", "");
  EXPECT_EQ(c.axes[0].profile, profiles::Kind::kSCurve);
  EXPECT_EQ(c.axes[0].profile_jerk_subs, 4U);
  std::string all;
  for (const auto& f : c.axes[0].eds_features) all += f + "\n";
  EXPECT_THAT(all, HasSubstr("S-curves in pp: yes (0x6086 jerk-limited ramp, profile jerk 0x60A4:01..04)"));
  const std::string e = error_of(pp("    profile: s-curve\n", actuator));
  EXPECT_THAT(e, HasSubstr("0x6086:00 and 0x60A4:01 must exist and be writable for S-curves")) << e;
  EXPECT_THAT(e, HasSubstr("S-curves in pp: no")) << e;
  // A trapezoid on the actuator: no profile jerk, so no 0x6086 written.
  EXPECT_EQ(parse(pp("", actuator), "jouled.yaml", "").axes[0].profile_jerk_subs, 0U);
  EXPECT_THAT(error_of(pp("    profile: optimal\n", vdrive)), HasSubstr("profile optimal cannot run in mode pp"));
  EXPECT_THAT(error_of(pp("    limits: {jerk: 2000}\n", vdrive)),
              HasSubstr("limits.jerk cannot be held by a trapezoid in mode pp"));
  EXPECT_THAT(error_of(pp("    profile: quadratic-spline\n    limits: {jerk: 2000}\n", vdrive)), "(accepted)");
}

// energy: the machine's default objective and efficiencies, each axis's own over it key by key;
// standby_power there or in motor:, not both; out-of-range values refused with their range.
TEST(Config, the_energy_objective_has_a_machine_default_and_a_per_axis_override) {
  const std::string two =
      R"(energy: {objective: battery, regen_efficiency: 0.5, motoring_efficiency: 0.9, standby_power: 2.0}
axes:
  - name: lift
    node: 2
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}
  - name: turn
    node: 3
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, standby_power: 0.5}
    energy: {regen_efficiency: 0}
)";
  const Config c = parse(two);
  const profiles::Motor& lift = c.axes[0].motor.model;
  EXPECT_EQ(lift.objective, profiles::Objective::kBattery);
  EXPECT_DOUBLE_EQ(lift.regen_efficiency, 0.5);
  EXPECT_DOUBLE_EQ(lift.motoring_efficiency, 0.9);
  EXPECT_DOUBLE_EQ(lift.standby_power_w, 2.0);
  const profiles::Motor& turn = c.axes[1].motor.model;
  EXPECT_EQ(turn.objective, profiles::Objective::kBattery);
  EXPECT_DOUBLE_EQ(turn.regen_efficiency, 0.0);
  EXPECT_DOUBLE_EQ(turn.motoring_efficiency, 0.9);
  EXPECT_DOUBLE_EQ(turn.standby_power_w, 0.5) << "the axis's own motor.standby_power";
  EXPECT_EQ(parse(kAxis).axes[0].motor.model.objective, profiles::Objective::kCopper) << "the paper's, by default";
  auto with = [](const std::string& energy) {
    std::string yaml = kAxis;
    yaml.replace(yaml.find("    motor:"), 0, "    energy: " + energy + "\n");
    return error_of(yaml);
  };
  EXPECT_THAT(with("{objective: money}"), HasSubstr("energy.objective = money: expected copper or battery"));
  EXPECT_THAT(with("{regen_efficiency: 1.5}"), HasSubstr("energy.regen_efficiency"));
  EXPECT_THAT(with("{motoring_efficiency: 0}"), HasSubstr("expected 0 < motoring_efficiency <= 1"));
  EXPECT_THAT(with("{efficiency: 0.5}"), HasSubstr("efficiency"));
  std::string both = kAxis;
  both.replace(both.find("torque_constant: 0.1}"), 21, "torque_constant: 0.1, standby_power: 1}");
  both += "    energy: {standby_power: 2}\n";
  EXPECT_THAT(error_of(both), HasSubstr("standby_power is given in motor: and in energy:"));
}

// dc_buses: the supplies axes share; each axis names its own with dc_bus. A brake resistor
// takes nothing back (regen_efficiency 0, and an explicit other value is refused); the axes of
// one supply agree on its efficiencies; an unknown or unused supply is refused with what to do.
TEST(Config, axes_name_the_dc_bus_they_share_and_its_brake_resistor) {
  const std::string base = R"(energy: {objective: battery, motoring_efficiency: 0.9}
dc_buses:
  - {name: battery, brake_resistor: true, stagger: true}
  - {name: arm}
axes:
  - name: lift
    node: 2
    dc_bus: battery
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}
  - name: turn
    node: 3
    dc_bus: battery
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}
  - name: arm
    node: 4
    dc_bus: arm
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}
)";
  const Config c = parse(base);
  ASSERT_EQ(c.dc_buses.size(), 2U);
  EXPECT_EQ(c.dc_buses[0].axes, (std::vector<std::size_t>{0, 1}));
  EXPECT_TRUE(c.dc_buses[0].brake_resistor);
  EXPECT_TRUE(c.dc_buses[0].stagger);
  EXPECT_DOUBLE_EQ(c.dc_buses[0].regen_efficiency, 0.0) << "a brake resistor takes nothing back";
  EXPECT_DOUBLE_EQ(c.axes[0].motor.model.regen_efficiency, 0.0);
  EXPECT_DOUBLE_EQ(c.dc_buses[0].motoring_efficiency, 0.9);
  EXPECT_FALSE(c.dc_buses[1].brake_resistor);
  EXPECT_DOUBLE_EQ(c.dc_buses[1].regen_efficiency, 1.0);
  EXPECT_EQ(c.axes[2].dc_bus, 1U);
  EXPECT_EQ(parse(kAxis).axes[0].dc_bus, kNoDcBus);
  auto edited = [&](const std::string& from, const std::string& to) {
    std::string y = base;
    y.replace(y.find(from), from.size(), to);
    return error_of(y);
  };
  EXPECT_THAT(edited("    dc_bus: arm\n", "    dc_bus: base\n"),
              HasSubstr("dc bus 'base' is not configured (dc_buses: battery, arm)"));
  EXPECT_THAT(edited("    dc_bus: arm\n", ""), HasSubstr("dc bus 'arm' has no axis"));
  EXPECT_THAT(edited("  - {name: arm}", "  - {name: battery}"), HasSubstr("dc bus name 'battery' is used twice"));
  EXPECT_THAT(edited("brake_resistor: true", "brake_resistor: maybe"), HasSubstr("brake_resistor"));
  EXPECT_THAT(edited("  - {name: arm}", "  - {name: arm, resistor: true}"), HasSubstr("resistor"));
  EXPECT_THAT(
      edited("    dc_bus: battery\n    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}\n  - name: arm",
             "    dc_bus: battery\n    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}\n    energy: "
             "{regen_efficiency: 0.5}\n  - name: arm"),
      HasSubstr("has a brake resistor, which burns braking energy, but regen_efficiency is 0.5"));
  EXPECT_THAT(
      edited("    dc_bus: battery\n    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}\n  - name: arm",
             "    dc_bus: battery\n    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1}\n    energy: "
             "{motoring_efficiency: 0.8}\n  - name: arm"),
      HasSubstr("axes 'lift' and 'turn' share dc bus 'battery' but not its efficiencies"));
}

TEST(Config, the_current_feedback_names_a_manufacturer_object_checked_against_the_eds) {
  const Config c =
      parse(kAxis + "    feedback: {current_mean: \"0x2010:00\", current_delay_us: 31.25}\n", "jouled.yaml", "");
  EXPECT_EQ(c.axes[0].current_mean_index, 0x2010);
  EXPECT_EQ(c.axes[0].current_mean_sub, 0);
  EXPECT_DOUBLE_EQ(c.axes[0].current_delay_s, 31.25e-6);
  EXPECT_EQ(parse(kAxis + "    feedback: {current_mean: \"0x2010\"}\n", "jouled.yaml", "").axes[0].current_mean_index,
            0x2010);
  for (const char* bad : {"0x20100", "0x1000:00", "0x2010:", "2010:00", "0x2010:00 x", "current"}) {
    EXPECT_THAT(error_of(kAxis + "    feedback: {current_mean: \"" + bad + "\"}\n"),
                HasSubstr("expected a manufacturer object as 0xIIII:SS"))
        << bad;
  }
  EXPECT_THAT(error_of(kAxis + "    feedback: {current_delay_us: -1}\n"), HasSubstr("feedback.current_delay_us"));
  EXPECT_THAT(error_of(kAxis + "    feedback: {delay: 1}\n"), HasSubstr("delay"));
  // The vdrive's EDS has 0x2010 PDO-mappable; an object it lacks is refused.
  EXPECT_EQ(error_of(kAxis + "    eds: ../drives/joule-vdrive.eds\n    feedback: {current_mean: \"0x2010:00\"}\n"),
            "(accepted)");
  EXPECT_THAT(error_of(kAxis + "    eds: ../drives/joule-vdrive.eds\n    feedback: {current_mean: \"0x2011:00\"}\n"),
              HasSubstr("0x2011:00"));
  // The mean current makes the second TPDO 8 bytes long.
  EXPECT_GT(parse(kAxis + "    feedback: {current_mean: \"0x2010:00\"}\n", "jouled.yaml", "").buses[0].load,
            parse(kAxis, "jouled.yaml", "").buses[0].load);
}

TEST(Config, supervision_and_encoder_keys_are_read_and_checked) {
  const Config c =
      parse("bus: {master_node_id: 100, master_heartbeat_ms: 50}\n" + kAxis +
                "    on_master_lost: disable\n    encoder_type: absolute\n    limits: {max_duration_s: 20}\n",
            "jouled.yaml", "");
  EXPECT_EQ(c.buses[0].master_node_id, 100U);
  EXPECT_EQ(c.buses[0].master_heartbeat, 50ms);
  EXPECT_EQ(c.axes[0].on_master_lost, MasterLost::kDisable);
  EXPECT_TRUE(c.axes[0].absolute_encoder);
  EXPECT_DOUBLE_EQ(c.axes[0].limits.max_duration_s, 20.0);
  EXPECT_FALSE(parse(kAxis, "jouled.yaml", "").axes[0].absolute_encoder);  // incremental unless said
  EXPECT_THAT(error_of(kAxis + "    on_master_lost: explode\n"),
              HasSubstr("expected quick_stop, disable, fault or none"));
  EXPECT_THAT(error_of(kAxis + "    encoder_type: optical\n"), HasSubstr("expected absolute or incremental"));
  EXPECT_THAT(error_of("bus: {master_node_id: 2}\n" + kAxis),
              HasSubstr("is jouled's own on bus 'can0' (master_node_id)"));
  EXPECT_THAT(error_of("bus: {master_node_id: 0}\n" + kAxis), HasSubstr("bus.master_node_id"));
  EXPECT_THAT(error_of(kAxis + "    limits: {max_duration_s: 1e9}\n"), HasSubstr("limits.max_duration_s"));
}

TEST(Config, an_axis_names_the_identity_of_its_drive_and_its_eds_adds_to_it) {
  const Config c =
      parse(kAxis + "    identity: {vendor_id: 0x4A4F554C, product_code: 1026, serial: \"0x2\"}\n", "jouled.yaml", "");
  EXPECT_EQ(c.axes[0].identity.vendor_id, 0x4A4F554Cu);
  EXPECT_EQ(c.axes[0].identity.product_code, 1026u);
  EXPECT_EQ(c.axes[0].identity.serial, 2u);
  EXPECT_FALSE(c.axes[0].identity.revision.has_value());
  EXPECT_THAT(error_of(kAxis + "    identity: {vendor_id: -1}\n"), HasSubstr("expected a 32-bit number"));
  EXPECT_THAT(error_of(kAxis + "    identity: {vendor_id: 0x1FFFFFFFF}\n"), HasSubstr("expected a 32-bit number"));
  EXPECT_THAT(error_of(kAxis + "    identity: {vendor: 1}\n"), HasSubstr("unknown key 'vendor'"));
  // joule-vdrive's EDS says who it is (0x1018:1-3): an axis with it expects that drive.
  const Config e = parse(kAxis + "    eds: ../drives/joule-vdrive.eds\n", "jouled.yaml", JOULE_SOURCE_DIR "/config");
  EXPECT_EQ(e.axes[0].identity.vendor_id, 0x4A4F554Cu);
  EXPECT_EQ(e.axes[0].identity.product_code, 0x402u);
  EXPECT_EQ(e.axes[0].identity.revision, 0x00010000u);
  EXPECT_THAT(error_of(kAxis + "    eds: ../drives/joule-vdrive.eds\n    identity: {product_code: 0x403}\n"),
              HasSubstr("identity says 0x00000403 but the EDS's ProductNumber is 0x00000402"));
}

TEST(Config, the_bus_load_is_computed_warned_and_refused) {
  EXPECT_EQ(frame_bits(8), 34U + 64U + (34U + 64U - 1U) / 4U + 13U);
  Config c = parse(kAxis + "bus: {bitrate: 1000000, sync_period_ms: 1}\n");
  EXPECT_NEAR(c.buses[0].load, (frame_bits(0) + frame_bits(6) + frame_bits(8) + frame_bits(4)) / 1000.0, 1e-12);
  EXPECT_TRUE(c.warnings.empty());
  std::string many = "bus: {bitrate: 500000, sync_period_ms: 2}\naxes:\n";
  for (int n = 2; n <= 3; ++n)
    many += "  - {name: a" + std::to_string(n) + ", node: " + std::to_string(n) + ", motor: {torque_constant: 0.1}}\n";
  c = parse(many);
  ASSERT_EQ(c.warnings.size(), 1U);
  EXPECT_THAT(c.warnings[0], HasSubstr("above 70 %"));
  EXPECT_EQ(max_axes(c), 2U);  // (1000 - 55) / 345 bits per axis at 500 kbit/s and 2 ms
  many += "  - {name: a4, node: 4, motor: {torque_constant: 0.1}}\n";
  EXPECT_THAT(error_of(many), HasSubstr("exceeds the bus (2 such axes fit)"));
  // At 1 Mbit/s: an axis with the mean current takes 115 + 135 + 135 bits, the SYNC 55.
  const std::string mean =
      "bus: {bitrate: 1000000, sync_period_ms: PERIOD}\naxes:\n  - {name: a, node: 2, motor: {torque_constant: 0.1}, "
      "feedback: {current_mean: \"0x2010:00\"}}\n";
  auto with_period = [&](const char* p) { return std::regex_replace(mean, std::regex("PERIOD"), p); };
  EXPECT_EQ(max_axes(parse(with_period("1"))), 2U);
  EXPECT_EQ(max_axes(parse(with_period("2"))), 5U);
  EXPECT_EQ(max_axes(parse(with_period("4"))), 10U);
}

TEST(Config, the_sync_source_and_counter_are_read_and_checked) {
  EXPECT_EQ(parse(kAxis).buses[0].sync, BusConfig::SyncSource::kAuto);
  EXPECT_EQ(parse(kAxis + "bus: {sync: kernel, sync_counter: 16}\n").buses[0].sync, BusConfig::SyncSource::kKernel);
  EXPECT_EQ(parse(kAxis + "bus: {sync: user}\n").buses[0].sync, BusConfig::SyncSource::kUser);
  EXPECT_EQ(parse(kAxis + "bus: {sync_counter: 240}\n").buses[0].sync_counter, 240U);
  EXPECT_THAT(error_of(kAxis + "bus: {sync: bcm}\n"),
              HasSubstr("bus.sync = bcm: expected auto, kernel (CAN_BCM) or user"));
  EXPECT_THAT(error_of(kAxis + "bus: {sync_counter: 1}\n"), HasSubstr("overflow is 2..240"));
  EXPECT_THAT(error_of(kAxis + "bus: {sync_counter: 241}\n"), HasSubstr("bus.sync_counter"));
  EXPECT_THAT(error_of(kAxis + "bus: {interface: sim, sync: kernel}\n"), HasSubstr("needs a CAN interface"));
  // The counter's byte counts in the load; the cycle's phase after a kernel SYNC lies after the
  // TPDOs and before the period's end.
  const Config c = parse(kAxis + "bus: {bitrate: 1000000, sync_period_ms: 2, sync_counter: 10}\n");
  EXPECT_NEAR(c.buses[0].load, (frame_bits(1) + frame_bits(6) + frame_bits(8) + frame_bits(4)) / 2000.0, 1e-12);
  const auto phase = cycle_phase(c);
  EXPECT_GT(phase, std::chrono::nanoseconds{(frame_bits(1) + frame_bits(8) + frame_bits(4)) * 1000});
  EXPECT_LT(phase, std::chrono::microseconds{2000});
}

TEST(Config, several_buses_each_with_its_axes_sync_and_load) {
  const std::string two = R"(buses:
  - {name: base, interface: can0, bitrate: 1000000, sync_period_ms: 2}
  - {name: arm, interface: can1, bitrate: 500000, sync_period_ms: 4, master_node_id: 100}
stop_all_on_fault: false
axes:
  - {name: left, bus: base, node: 2, motor: {torque_constant: 0.1}}
  - {name: right, bus: base, node: 3, motor: {torque_constant: 0.1}}
  - {name: shoulder, bus: arm, node: 2, motor: {torque_constant: 0.1}}
)";
  const Config c = parse(two);
  ASSERT_EQ(c.buses.size(), 2U);
  EXPECT_EQ(c.buses[1].name, "arm");
  EXPECT_EQ(c.buses[1].interface, "can1");
  EXPECT_EQ(c.buses[1].sync_period, 4ms);
  EXPECT_EQ(c.buses[1].master_node_id, 100U);
  EXPECT_FALSE(c.stop_all_on_fault);
  EXPECT_EQ(c.axes[2].bus, 1U);  // node 2 on another bus is another node
  EXPECT_EQ(c.axes_on(0), (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(c.axes_on(1), (std::vector<std::size_t>{2}));
  // Each bus's load counts its own axes at its own rate and period.
  EXPECT_NEAR(c.buses[0].load, (frame_bits(0) + 2 * (frame_bits(6) + frame_bits(8) + frame_bits(4))) / 2000.0, 1e-12);
  EXPECT_NEAR(c.buses[1].load, (frame_bits(0) + frame_bits(6) + frame_bits(8) + frame_bits(4)) / 2000.0, 1e-12);
  EXPECT_TRUE(parse(kAxis).stop_all_on_fault);    // the default: one machine
  EXPECT_EQ(parse(kAxis).buses[0].name, "can0");  // the single bus is named after its interface
  EXPECT_EQ(parse("bus: {interface: can1}\n" + kAxis + "    bus: can1\n").axes[0].bus, 0U);

  auto replace_in = [](std::string text, const std::string& from, const std::string& to) {
    const auto at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    return text;
  };
  auto replace = [&](const std::string& from, const std::string& to) { return replace_in(two, from, to); };
  EXPECT_THAT(error_of(replace("bus: arm", "bus: wrist")),
              HasSubstr("bus 'wrist' is not configured (buses: base, arm)"));
  EXPECT_THAT(error_of(replace(", bus: arm", "")), HasSubstr("axis 'shoulder' needs 'bus'"));
  EXPECT_THAT(error_of(replace("name: arm, interface: can1", "name: arm, interface: can0")),
              HasSubstr("interface can0 is given to two buses"));
  EXPECT_THAT(error_of(replace("name: arm,", "name: base,")), HasSubstr("bus name 'base' is used twice"));
  EXPECT_THAT(error_of(replace("name: arm,", "")), HasSubstr("buses[1] needs 'name'"));
  EXPECT_THAT(error_of(replace("name: arm,", "name: \"a b\",")), HasSubstr("expected 1..32 letters"));
  EXPECT_THAT(error_of(replace("right, bus: base, node: 3", "right, bus: base, node: 2")),
              HasSubstr("node 2 is used by two axes on bus 'base'"));
  EXPECT_THAT(error_of(replace("shoulder, bus: arm, node: 2", "shoulder, bus: arm, node: 100")),
              HasSubstr("node 100 is jouled's own on bus 'arm'"));
  EXPECT_THAT(error_of(replace("bitrate: 500000,", "bitrat: 500000,")), HasSubstr("unknown key 'bitrat' in buses[1]"));
  EXPECT_THAT(error_of(replace("sync_period_ms: 4", "sync_period_ms: 0")), HasSubstr("buses[1].sync_period_ms"));
  EXPECT_THAT(error_of(replace("  - {name: shoulder, bus: arm, node: 2, motor: {torque_constant: 0.1}}\n", "")),
              HasSubstr("bus 'arm' has no axis"));
  EXPECT_THAT(error_of("bus: {interface: can0}\n" + two), HasSubstr("give one bus as bus: or a list as buses:"));
  EXPECT_THAT(error_of("buses: []\n" + kAxis), HasSubstr("buses: expected a list of 1..8 buses"));
  // Two simulated buses are two in-process networks.
  const std::string sims =
      replace_in(replace("interface: can0", "interface: sim"), "interface: can1", "interface: sim");
  EXPECT_EQ(parse(sims).buses[1].interface, "sim");
  // Its drives run on an ordinary thread: a lost feedback takes 500 ms there unless configured.
  const Config one_sim = parse(replace("interface: can0", "interface: sim"));
  for (const AxisConfig& a : one_sim.axes) {
    EXPECT_EQ(a.feedback_timeout, a.bus == 0 ? kSimulatedFeedbackTimeout : std::chrono::milliseconds{0}) << a.name;
  }
  const Config set = parse(replace_in(replace("interface: can0", "interface: sim"), "right, bus: base, node: 3",
                                      "right, bus: base, node: 3, feedback_timeout_ms: 40"));
  EXPECT_EQ(set.axes[1].feedback_timeout, std::chrono::milliseconds{40});
}

}  // namespace
}  // namespace joule::config
