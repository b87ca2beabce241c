// SPDX-License-Identifier: Apache-2.0
#include "joule/drives/setup.hpp"
#include "joule/canopen/hex.hpp"

#include <algorithm>
#include <array>
#include <cstdio>

namespace joule::drives {

using namespace joule::canopen;

namespace {

std::uint32_t read_u32(Bus& bus, NodeId node, std::uint16_t index, std::uint8_t sub, const SdoConfig& sdo,
                       const char* what, std::error_code* soft = nullptr) {
  std::vector<std::uint8_t> v;
  if (std::error_code ec = sdo_upload(bus, node, index, sub, v, sdo, SdoMode::kSegmented)) {
    if (soft) {
      *soft = ec;
      return 0;
    }
    throw DriveSetupError("node " + std::to_string(node) + ": reading " + what + " " + object_address(index, sub) +
                          ": " + ec.message());
  }
  std::uint32_t out = 0;
  for (std::size_t i = 0; i < v.size() && i < 4; ++i) out |= std::uint32_t{v[i]} << (8 * i);
  return out;
}

}  // namespace

std::string mode_list(std::uint32_t bits) {
  std::string out;
  for (Mode m : {Mode::kProfilePosition, Mode::kVelocity, Mode::kProfileVelocity, Mode::kProfileTorque, Mode::kHoming,
                 Mode::kInterpolatedPosition, Mode::kCyclicSynchronousPosition, Mode::kCyclicSynchronousVelocity,
                 Mode::kCyclicSynchronousTorque}) {
    if ((bits & supported_mode_bit(m)) != 0) out += (out.empty() ? "" : ", ") + std::string(to_string(m));
  }
  return out.empty() ? "none" : out;
}

Mode to_mode(StreamMode mode) noexcept {
  switch (mode) {
    case StreamMode::kCsp: return Mode::kCyclicSynchronousPosition;
    case StreamMode::kCsv: return Mode::kCyclicSynchronousVelocity;
    case StreamMode::kPp: return Mode::kProfilePosition;
  }
  return Mode::kCyclicSynchronousPosition;
}

std::pair<std::uint8_t, std::int8_t> interpolation_period(std::chrono::microseconds period) {
  const long long us = period.count();
  if (us > 0) {
    // Milliseconds first: the unit every drive implements (many implement no other), then finer.
    constexpr std::array<int, 7> kOrder{-3, -4, -5, -6, -2, -1, 0};
    for (int index : kOrder) {
      long long unit_us = 1;  // µs in 10^index s
      for (int e = index; e > -6; --e) unit_us *= 10;
      if (us % unit_us == 0 && us / unit_us >= 1 && us / unit_us <= 255) {
        return {static_cast<std::uint8_t>(us / unit_us), static_cast<std::int8_t>(index)};
      }
    }
  }
  throw std::invalid_argument("a SYNC period of " + std::to_string(us) +
                              " us cannot be written to 0x60C2 (value 1..255 times 10^-6..10^0 s)");
}

PdoConfig cycle_rpdo(const DriveSetupConfig& c) {
  PdoConfig p;
  p.direction = PdoDirection::kReceive;
  p.number = c.layout.rpdo;
  p.transmission_type = 1;  // act on every SYNC
  p.mapping = PdoMapping::of(
      {{od::kControlword, 0, 16}, {targets_position(c.mode) ? od::kTargetPosition : od::kTargetVelocity, 0, 32}});
  return p;
}

std::string_view to_string(CurrentFeedback f) noexcept {
  switch (f) {
    case CurrentFeedback::kCurrent: return "current actual value 0x6078";
    case CurrentFeedback::kTorque: return "torque actual value 0x6077";
    case CurrentFeedback::kNone: return "none";
  }
  return "none";
}

PdoConfig cycle_tpdo(const DriveSetupConfig& c, CurrentFeedback feedback) {
  PdoConfig p;
  p.direction = PdoDirection::kTransmit;
  p.number = c.layout.tpdo;
  p.transmission_type = 1;  // answer every SYNC
  if (feedback == CurrentFeedback::kNone) {
    p.mapping = PdoMapping::of({{od::kStatusword, 0, 16}, {od::kPositionActualValue, 0, 32}});
  } else {
    p.mapping = PdoMapping::of(
        {{od::kStatusword, 0, 16},
         {od::kPositionActualValue, 0, 32},
         {feedback == CurrentFeedback::kCurrent ? od::kCurrentActualValue : od::kTorqueActualValue, 0, 16}});
  }
  return p;
}

PdoConfig cycle_velocity_tpdo(const DriveSetupConfig& c) {
  // 2 + 4 + 2 bytes leave no room for 0x606C in the first TPDO.
  PdoConfig p;
  p.direction = PdoDirection::kTransmit;
  p.number = c.layout.velocity_tpdo != 0 ? c.layout.velocity_tpdo : c.layout.tpdo + 1;
  p.transmission_type = 1;
  p.mapping = c.current_mean_index == 0
                  ? PdoMapping::of({{od::kVelocityActualValue, 0, 32}})
                  : PdoMapping::of({{od::kVelocityActualValue, 0, 32}, {c.current_mean_index, c.current_mean_sub, 32}});
  return p;
}

std::vector<SdoWrite> setup_writes(const DriveSetupConfig& c, CurrentFeedback feedback) {
  std::vector<SdoWrite> w;
  if (!c.layout.fixed) {
    w = pdo_configuration(cycle_rpdo(c), c.node);
    const auto t = pdo_configuration(cycle_tpdo(c, feedback), c.node);
    w.insert(w.end(), t.begin(), t.end());
    if (c.layout.velocity_tpdo != 0) {
      const auto tv = pdo_configuration(cycle_velocity_tpdo(c), c.node);
      w.insert(w.end(), tv.begin(), tv.end());
    }
  } else {
    // The drive's own fixed mappings are used as they are: only made synchronous where they can
    // be (a fixed transmission type was checked against the EDS).
    w.push_back({static_cast<std::uint16_t>(canopen::od::kRpdoCommunicationBase + c.layout.rpdo - 1), 2, 1, 1});
    for (unsigned n : {c.layout.tpdo, c.layout.velocity_tpdo}) {
      if (n != 0) w.push_back({static_cast<std::uint16_t>(canopen::od::kTpdoCommunicationBase + n - 1), 2, 1, 1});
    }
  }
  if (c.mode != StreamMode::kPp) {  // the drive's own generator needs no interpolation period
    const auto [value, index] = interpolation_period(c.sync_period);
    w.push_back({od::kInterpolationTimePeriod, 1, value, 1});
    w.push_back({od::kInterpolationTimePeriod, 2, static_cast<std::uint8_t>(index), 1});
  }
  w.push_back({od::kModesOfOperation, 0, static_cast<std::uint8_t>(static_cast<std::int8_t>(to_mode(c.mode))), 1});
  // The SYNC interval (CiA 301): what a drive watches the SYNC with, and times itself by outside
  // the interpolated modes. A drive without it does without.
  w.push_back({canopen::od::kCommunicationCyclePeriod, 0,
               static_cast<std::uint32_t>(std::clamp<long long>(c.sync_period.count(), 0, 0xFFFFFFFFLL)), 4});
  w.push_back({canopen::od::kProducerHeartbeatTime, 0, static_cast<std::uint32_t>(c.heartbeat.count()), 2});
  if (c.quick_stop_deceleration != 0) w.push_back({od::kQuickStopDeceleration, 0, c.quick_stop_deceleration, 4});
  if (c.quick_stop_option >= 0)
    w.push_back({od::kQuickStopOptionCode, 0, static_cast<std::uint16_t>(c.quick_stop_option), 2});
  if (c.following_error_window != 0) w.push_back({od::kFollowingErrorWindow, 0, c.following_error_window, 4});
  if (c.brake_output) {
    w.push_back({od::kDigitalOutputs, 2, od::kSetBrake, 4});  // the mask: jouled owns bit 0
    w.push_back({od::kDigitalOutputs, 1, od::kSetBrake, 4});  // engaged until jouled releases it
  }
  if (c.homing) {
    const HomingSetup& h = *c.homing;
    w.push_back({od::kHomingMethod, 0, static_cast<std::uint8_t>(h.method), 1});
    if (h.speed_search != 0) w.push_back({od::kHomingSpeeds, 1, h.speed_search, 4});
    if (h.speed_zero != 0) w.push_back({od::kHomingSpeeds, 2, h.speed_zero, 4});
    if (h.acceleration != 0) w.push_back({od::kHomingAcceleration, 0, h.acceleration, 4});
    if (h.offset != 0) w.push_back({od::kHomeOffset, 0, static_cast<std::uint32_t>(h.offset), 4});
  }
  return w;
}

namespace {

// The device type, and the identity the config names: a swapped drive must not move with another
// drive's tuning.
void check_identity(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& info) {
  const std::string who = "node " + std::to_string(c.node);
  info.device_type = read_u32(bus, c.node, canopen::od::kDeviceType, 0, sdo, "the device type");
  // The node must be the drive this axis is configured for: a swapped drive must not move with
  // another drive's tuning.
  const std::pair<const std::optional<std::uint32_t>*, std::pair<std::uint8_t, const char*>> identity[] = {
      {&c.identity.vendor_id, {1, "vendor-ID"}},
      {&c.identity.product_code, {2, "product code"}},
      {&c.identity.revision, {3, "revision number"}},
      {&c.identity.serial, {4, "serial number"}}};
  if (c.identity.device_type && *c.identity.device_type != info.device_type) {
    throw DriveSetupError(who + " is not the drive this axis is configured for: its device type 0x1000 is " +
                          hex32(info.device_type) + ", identity.device_type says " + hex32(*c.identity.device_type));
  }
  for (const auto& [expected, what] : identity) {
    if (!*expected) continue;
    const std::uint32_t actual = read_u32(bus, c.node, canopen::od::kIdentityObject, what.first, sdo, what.second);
    if (actual != **expected) {
      throw DriveSetupError(who + " is not the drive this axis is configured for: its " + what.second + " (0x1018:0" +
                            std::to_string(what.first) + ") is " + hex32(actual) + ", the config says " +
                            hex32(**expected) + "; a swapped drive must not move with another drive's tuning");
    }
  }
  if ((info.device_type & 0xFFFF) != 402) {
    throw DriveSetupError(who + " is not a CiA 402 drive (0x1000 = " + hex32(info.device_type) + ", profile " +
                          std::to_string(info.device_type & 0xFFFF) + ")");
  }
}

// The mode of operation (and homing where configured) among the drive's modes (0x6502).
void check_modes(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& info) {
  const std::string who = "node " + std::to_string(c.node);
  info.supported_modes = read_u32(bus, c.node, od::kSupportedDriveModes, 0, sdo, "the supported drive modes");
  const Mode mode = to_mode(c.mode);
  if ((info.supported_modes & supported_mode_bit(mode)) == 0) {
    throw DriveSetupError(who + " does not support " + std::string(to_string(mode)) +
                          "; 0x6502 = " + hex32(info.supported_modes) + " (" + mode_list(info.supported_modes) + ")");
  }
  if (c.homing && (info.supported_modes & supported_mode_bit(Mode::kHoming)) == 0) {
    throw DriveSetupError(who + " does not support homing mode (0x6502 bit 5); 0x6502 = " +
                          hex32(info.supported_modes) + " (" + mode_list(info.supported_modes) +
                          "): remove homing from this axis, or home it another way and set encoder_type: absolute");
  }
}

// The rated current (or the configured one) and what the drive measures current with.
void read_current_feedback(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& info) {
  const std::string who = "node " + std::to_string(c.node);
  // A drive without 0x6075 (some offer less) takes the configured rated current instead.
  std::error_code no_rated;
  info.rated_current_ma = read_u32(bus, c.node, od::kMotorRatedCurrent, 0, sdo, "the motor rated current", &no_rated);
  info.has_rated_current = !no_rated;
  if (no_rated) {
    if (no_rated != SdoAbort::kObjectDoesNotExist || c.rated_current_ma == 0) {
      throw DriveSetupError(who + ": reading the motor rated current 0x6075:00: " + no_rated.message() +
                            (no_rated == SdoAbort::kObjectDoesNotExist
                                 ? "; the drive lacks it: set motor.rated_current for this axis"
                                 : ""));
    }
    info.rated_current_ma = c.rated_current_ma;
  }
  std::error_code no_current;
  read_u32(bus, c.node, od::kCurrentActualValue, 0, sdo, "the current actual value", &no_current);
  info.has_current_actual = !no_current;
  if (!info.has_current_actual && no_current != SdoAbort::kObjectDoesNotExist) {
    throw DriveSetupError(who + ": reading the current actual value 0x6078:00: " + no_current.message());
  }
  if (!info.has_current_actual) {  // the torque instead, or neither (the energy is then unmeasured)
    std::error_code no_torque;
    read_u32(bus, c.node, od::kTorqueActualValue, 0, sdo, "the torque actual value", &no_torque);
    info.has_torque_actual = !no_torque;
    if (no_torque && no_torque != SdoAbort::kObjectDoesNotExist) {
      throw DriveSetupError(who + ": reading the torque actual value 0x6077:00: " + no_torque.message());
    }
  }
  info.current_feedback = info.has_current_actual  ? CurrentFeedback::kCurrent
                          : info.has_torque_actual ? CurrentFeedback::kTorque
                                                   : CurrentFeedback::kNone;
  if (c.layout.fixed) info.current_feedback = c.layout.current;  // what the drive's fixed TPDO carries
}

// The configured period-mean current object: readable, an INTEGER32.
void check_current_mean(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& /*info*/) {
  const std::string who = "node " + std::to_string(c.node);
  if (c.current_mean_index != 0) {
    std::vector<std::uint8_t> v;
    if (std::error_code ec =
            sdo_upload(bus, c.node, c.current_mean_index, c.current_mean_sub, v, sdo, SdoMode::kSegmented)) {
      throw DriveSetupError(who + ": the configured current_mean object " +
                            object_address(c.current_mean_index, c.current_mean_sub) +
                            " cannot be read: " + ec.message() + " (remove current_mean to use 0x6078 alone)");
    }
    if (v.size() != 4) {
      throw DriveSetupError(who + ": the configured current_mean object holds " + std::to_string(v.size()) +
                            " bytes; it must be an INTEGER32 in mA");
    }
  }
}

// The PDOs, the period, the mode, the heartbeat, the quick stop, the brake and homing.
void write_setup(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& info) {
  const std::string who = "node " + std::to_string(c.node);
  for (const SdoWrite& w : setup_writes(c, info.current_feedback)) {
    std::error_code ec = perform(bus, c.node, w, sdo);
    // A drive without a quick stop still runs: jouled disables its voltage on a fault instead.
    if (ec == SdoAbort::kObjectDoesNotExist &&
        (w.index == od::kQuickStopOptionCode || w.index == od::kQuickStopDeceleration)) {
      info.quick_stop = false;
      continue;
    }
    const bool fixed_pdo_type = c.layout.fixed && w.sub == 2 && w.index >= canopen::od::kRpdoCommunicationBase &&
                                w.index < canopen::od::kTpdoCommunicationBase + 0x200;
    if (fixed_pdo_type && (ec == SdoAbort::kWriteOfReadOnly || ec == SdoAbort::kObjectDoesNotExist)) continue;
    if (w.index == canopen::od::kCommunicationCyclePeriod &&
        (ec == SdoAbort::kObjectDoesNotExist || ec == SdoAbort::kWriteOfReadOnly)) {
      continue;
    }
    // A drive without its own following-error window (or a fixed one) keeps jouled's check alone.
    if (w.index == od::kFollowingErrorWindow &&
        (ec == SdoAbort::kObjectDoesNotExist || ec == SdoAbort::kWriteOfReadOnly)) {
      continue;
    }
    if (w.index == od::kFollowingErrorWindow && !ec) info.following_error_window = true;
    if (ec) throw DriveSetupError(who + ": " + describe_failure(w, ec));
  }
  if (c.quick_stop_option < 0 && info.quick_stop) {  // not written: it must exist all the same
    std::error_code none;
    read_u32(bus, c.node, od::kQuickStopOptionCode, 0, sdo, "the quick stop option code", &none);
    if (none == SdoAbort::kObjectDoesNotExist) info.quick_stop = false;
  }
}

void supervise_master(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo, DriveInfo& info) {
  // Supervision of the master: a drive without 0x1016 or 0x6007 still runs, and is reported.
  if (c.master_node != 0 && c.master_timeout.count() > 0) {
    const auto ms = static_cast<std::uint32_t>(std::min<long long>(c.master_timeout.count(), 0xFFFF));
    const SdoWrite consumer{canopen::od::kConsumerHeartbeatTime, 1, (std::uint32_t{c.master_node} << 16) | ms, 4};
    const SdoWrite reaction{od::kAbortConnectionOptionCode, 0, static_cast<std::uint16_t>(c.abort_connection_option),
                            2};
    info.supervised = true;
    for (const SdoWrite& w : {consumer, reaction}) {
      if (std::error_code ec = perform(bus, c.node, w, sdo)) {
        info.supervised = false;
        info.supervision_problem = describe_failure(w, ec);
        break;
      }
    }
  }
}

}  // namespace

DriveInfo setup_drive(Bus& bus, const DriveSetupConfig& c, const SdoConfig& sdo) {
  DriveInfo info;
  check_identity(bus, c, sdo, info);
  check_modes(bus, c, sdo, info);
  read_current_feedback(bus, c, sdo, info);
  check_current_mean(bus, c, sdo, info);
  write_setup(bus, c, sdo, info);
  supervise_master(bus, c, sdo, info);
  return info;
}
}  // namespace joule::drives
