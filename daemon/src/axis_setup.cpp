// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/startup.hpp"

// The setup of an axis's drive over SDO, and the cycle's view of an axis: what jouled's
// configuration asks of each drive, in the drive's units.

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "joule/canopen/little_endian.hpp"

namespace joule::daemon {
namespace {

// Increments at the motor per radian of the axis: what every position, speed and acceleration
// written to the drive is scaled by.
double increments_per_rad(const config::AxisConfig& a) noexcept {
  return a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
}

}  // namespace

double quick_stop_deceleration(const config::AxisConfig& a) noexcept {
  if (a.quick_stop.deceleration_rad_s2) return *a.quick_stop.deceleration_rad_s2;
  return a.limits.motion.has_acceleration() ? a.limits.motion.acceleration : 0.0;
}

AxisSetup axis_setup(const config::AxisConfig& a, const drives::DriveUnits& units,
                     drives::CurrentFeedback current_feedback, bool quick_stop) {
  AxisSetup s;
  s.node = static_cast<canopen::NodeId>(a.node);
  s.mode = a.mode;
  s.layout = a.pdo_layout;
  s.units = units;
  s.current_feedback = current_feedback;
  s.current_mean = a.current_mean_index != 0;
  s.absolute_encoder = a.absolute_encoder;
  s.needs_homing = a.needs_homing();
  if (a.homing) s.homing_timeout = a.homing->timeout;
  s.current_delay_s = a.current_delay_s;
  s.motor = axis_motor(a);
  s.motion = a.limits.motion;
  s.position_min_rad = a.limits.position_min_rad;
  s.position_max_rad = a.limits.position_max_rad;
  s.current_limit_a = a.limits.current_a;
  s.position_tolerance_rad = a.position_tolerance_rad;
  s.following_error_rad = a.limits.following_error_rad;
  s.settle_timeout = a.settle_timeout;
  s.jog_acceleration_rad_s2 = a.velocity_commands.acceleration_rad_s2;
  s.heartbeat_timeout = a.heartbeat_timeout;
  s.feedback_timeout = a.feedback_timeout;
  s.quick_stop = quick_stop;
  s.quick_stop_deceleration_rad_s2 = quick_stop_deceleration(a);
  return s;
}

// Drive setup over SDO on `bus`: blocking, and it touches nothing of the daemon's, so that a
// node that booted again is configured on its own thread. What it would log comes back with it.
drives::HomingSetup homing_setup(const config::AxisConfig& a) {
  const config::HomingConfig& h = *a.homing;
  const double inc_per_rad = increments_per_rad(a);
  auto u32 = [&](double v) {
    return static_cast<std::uint32_t>(std::clamp(std::round(v * inc_per_rad), 0.0, 4294967295.0));
  };
  drives::HomingSetup s;
  s.method = static_cast<std::int8_t>(h.method);
  s.speed_search = u32(h.speed_search_rad_s);
  s.speed_zero = u32(h.speed_zero_rad_s);
  s.acceleration = u32(h.acceleration_rad_s2);
  s.offset = static_cast<std::int32_t>(std::clamp(std::round(h.offset_rad * inc_per_rad), -2147483648.0, 2147483647.0));
  return s;
}

namespace {

// What the drive is to be set up with, from the axis and its bus.
drives::DriveSetupConfig drive_setup_config(const config::AxisConfig& a, const config::BusConfig& b) {
  drives::DriveSetupConfig dc;
  dc.node = static_cast<canopen::NodeId>(a.node);
  dc.mode = a.mode;
  dc.layout = a.pdo_layout;
  dc.sync_period = b.sync_period;
  dc.heartbeat = std::max(std::chrono::milliseconds{1}, a.heartbeat_timeout / 3);
  dc.current_mean_index = a.current_mean_index;
  dc.identity = a.identity;
  if (b.master_heartbeat.count() > 0) {
    dc.master_node = static_cast<canopen::NodeId>(b.master_node_id);
    dc.master_timeout = 3 * b.master_heartbeat;  // three heartbeats missed
    dc.abort_connection_option = static_cast<std::int16_t>(a.on_master_lost);
  }
  dc.current_mean_sub = a.current_mean_sub;
  if (const double q = quick_stop_deceleration(a); q > 0.0) {
    const double inc_per_rad_s2 = increments_per_rad(a);
    dc.quick_stop_deceleration =
        static_cast<std::uint32_t>(std::clamp(std::round(q * inc_per_rad_s2), 1.0, 4294967295.0));
  }
  // The drive's own window, twice jouled's limit: jouled reacts first while it steers, the drive
  // on its own encoder once nobody does.
  if (a.limits.following_error_rad > 0.0) {
    dc.following_error_window = static_cast<std::uint32_t>(
        std::clamp(std::round(2.0 * a.limits.following_error_rad * increments_per_rad(a)), 1.0, 4294967295.0));
  }
  if (a.quick_stop.option_code) dc.quick_stop_option = static_cast<std::int16_t>(*a.quick_stop.option_code);
  dc.brake_output = a.brake.control == config::BrakeConfig::Control::kJouled;
  if (a.homing) dc.homing = homing_setup(a);
  dc.rated_current_ma = static_cast<std::uint32_t>(std::clamp(std::round(a.motor.rated_current_a * 1000.0), 0.0, 4e9));
  return dc;
}

// What the drive lacks, in notes: supervision of the master, a quick stop, its rated current.
void note_what_is_missing(const config::AxisConfig& a, const drives::DriveSetupConfig& dc,
                          const drives::DriveInfo& info, Configured& out) {
  if (dc.master_node != 0 && !info.supervised) {
    out.notes.emplace_back(Priority::kWarning,
                           "axis '" + a.name + "': the drive does not consume jouled's heartbeat (" +
                               info.supervision_problem + "): it will not stop by itself if jouled dies");
  }
  if (!info.quick_stop) {
    out.notes.emplace_back(Priority::kWarning,
                           "axis '" + a.name +
                               "': the drive has no quick stop (0x605A/0x6085): a fault jouled detects disables "
                               "its voltage instead, and the motor coasts");
  }
  if (!info.has_rated_current) {
    out.notes.emplace_back(Priority::kNotice,
                           "axis '" + a.name +
                               "': the drive has no motor rated current (0x6075): motor.rated_current " +
                               std::to_string(a.motor.rated_current_a) + " A scales its current feedback");
  }
}

// The current that scales the drive's current feedback: 0x6075, else motor.rated_current.
double rated_current(const config::AxisConfig& a, const drives::DriveInfo& info, Configured& out) {
  double rated = info.rated_current_ma / 1000.0;
  if (rated <= 0) rated = a.motor.rated_current_a;
  if (rated <= 0) {
    throw std::runtime_error(
        "axis '" + a.name + "': node " + std::to_string(a.node) +
        " reports rated current 0 (0x6075) and motor.rated_current is not set: the current feedback cannot be scaled");
  }
  if (a.motor.rated_current_a > 0 && std::abs(a.motor.rated_current_a - rated) > 0.01 * rated) {
    char m[200];
    std::snprintf(m, sizeof m,
                  "axis '%s': motor.rated_current %.4g A differs from the drive's 0x6075 %.4g A; the drive's value "
                  "scales the feedback",
                  a.name.c_str(), a.motor.rated_current_a, rated);
    out.notes.emplace_back(Priority::kWarning, m);
  }
  return rated;
}

// How the drive measures current: 0x6078, the torque 0x6077 over K (its rated torque read), or not at all.
void current_feedback_units(canopen::Bus& bus, const config::AxisConfig& a, const drives::DriveSetupConfig& dc,
                            const canopen::SdoConfig& sdo, const drives::DriveInfo& info, Configured& out) {
  drives::DriveUnits& u = out.units;
  if (info.current_feedback == drives::CurrentFeedback::kTorque) {
    std::vector<std::uint8_t> bytes;
    if (!canopen::sdo_upload(bus, dc.node, drives::od::kMotorRatedTorque, 0, bytes, sdo) && bytes.size() >= 4) {
      u.rated_torque_nm = static_cast<double>(canopen::load_le32(bytes)) / 1000.0;
    }
    out.notes.emplace_back(
        Priority::kWarning,
        "axis '" + a.name +
            "': the drive has no current actual value (0x6078); current is estimated from torque (0x6077)");
  } else if (info.current_feedback == drives::CurrentFeedback::kNone) {
    out.notes.emplace_back(Priority::kWarning,
                           "axis '" + a.name +
                               "': the drive has neither current (0x6078) nor torque (0x6077) actual value: it "
                               "moves, but its moves' energy is not measured (measured_* null in moves.jsonl)");
  }
}

}  // namespace

Configured setup_axis(canopen::Bus& bus, const config::AxisConfig& a, const config::BusConfig& b) {
  Configured out;
  const drives::DriveSetupConfig dc = drive_setup_config(a, b);
  canopen::SdoConfig sdo;
  sdo.timeout = b.sdo_timeout;
  sdo.retries = 2;
  drives::DriveInfo info;
  try {
    info = drives::setup_drive(bus, dc, sdo);
  } catch (const std::exception& e) {
    throw std::runtime_error("axis '" + a.name + "': " + e.what());
  }
  drives::DriveUnits& u = out.units;
  u.increments_per_revolution = a.encoder_increments;
  u.gear_ratio = a.gear_ratio;
  out.quick_stop = info.quick_stop;
  note_what_is_missing(a, dc, info, out);
  u.rated_current_a = rated_current(a, info, out);
  current_feedback_units(bus, a, dc, sdo, info, out);
  if (const std::string bad = u.validate(); !bad.empty()) throw std::runtime_error("axis '" + a.name + "': " + bad);
  out.current_feedback = info.current_feedback;
  return out;
}

}  // namespace joule::daemon
