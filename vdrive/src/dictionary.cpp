// SPDX-License-Identifier: Apache-2.0
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numbers>

#include "joule/canopen/little_endian.hpp"
#include "joule/vdrive/cia402_slave.hpp"
#include "joule/vdrive/virtual_drive.hpp"

#include "joule/canopen/eds.hpp"

// joule-vdrive's object dictionary, built in named pieces.
namespace joule::vdrive {

using namespace joule::canopen;
using namespace joule::canopen::slave;
using namespace joule::drives;
namespace dod = joule::drives::od;

namespace {

ObjectEntry string_entry(std::uint16_t index, const std::string& name, const std::string& value) {
  ObjectEntry e;
  e.index = index;
  e.name = name;
  e.type = DataType::kVisibleString;
  e.access = Access::kConst;
  e.value.assign(value.begin(), value.end());
  return e;
}

ObjectEntry real64_entry(std::uint16_t index, std::uint8_t sub, const std::string& name) {
  ObjectEntry e;
  e.index = index;
  e.sub = sub;
  e.name = name;
  e.type = DataType::kReal64;
  e.access = Access::kReadOnly;
  e.value.assign(8, 0);
  return e;
}

// The modes of operation the drive offers (0x6502), and the only ones 0x6060 takes.
constexpr std::array kOfferedModes{Mode::kProfilePosition, Mode::kProfileVelocity, Mode::kHoming,
                                   Mode::kCyclicSynchronousPosition, Mode::kCyclicSynchronousVelocity};

bool offered(std::int8_t mode) noexcept {
  return std::any_of(kOfferedModes.begin(), kOfferedModes.end(),
                     [mode](Mode m) { return static_cast<std::int8_t>(m) == mode; });
}

std::uint32_t offered_mode_bits() noexcept {
  std::uint32_t bits = 0;
  for (Mode m : kOfferedModes) bits |= supported_mode_bit(m);
  return bits;
}

void store_u32(ObjectEntry& e, std::uint32_t v) {
  e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
             static_cast<std::uint8_t>(v >> 24)};
}

double load_real64(const ObjectEntry& e) {
  std::uint64_t raw = 0;
  for (std::size_t i = 0; i < 8 && i < e.value.size(); ++i) raw |= static_cast<std::uint64_t>(e.value[i]) << (8 * i);
  double v = 0.0;
  std::memcpy(&v, &raw, 8);
  return v;
}

void store_real64(ObjectEntry& e, double v) {
  std::uint64_t raw = 0;
  std::memcpy(&raw, &v, 8);
  for (std::size_t i = 0; i < 8; ++i) e.value[i] = static_cast<std::uint8_t>(raw >> (8 * i));
}

}  // namespace

void VirtualDrive::build_dictionary() {
  add_identity();
  add_device_control();
  add_feedback();
  add_motion();
  add_homing();
  add_truth();
  add_type_tests();
  add_fault_injection();
}

// CiA 301: device type, names, identity and the producer heartbeat.
void VirtualDrive::add_identity() {
  od_.add(canopen::od::kDeviceType, 0, "Device type", DataType::kUnsigned32, Access::kReadOnly, 0x00020192);
  od_.add(string_entry(canopen::od::kManufacturerDeviceName, "Manufacturer device name", config_.name));
  od_.add(string_entry(canopen::od::kManufacturerHardwareVersion, "Manufacturer hardware version", "virtual"));
  od_.add(string_entry(canopen::od::kManufacturerSoftwareVersion, "Manufacturer software version", "joule 0.1"));
  // The SYNC interval in µs (CiA 301), which a SYNC-producing master writes: the drive's time step
  // when it is stepped by the SYNC outside the interpolated modes (their step is 0x60C2).
  od_.add(canopen::od::kCommunicationCyclePeriod, 0, "Communication cycle period", DataType::kUnsigned32,
          Access::kReadWrite, 0);
  od_.add(canopen::od::kProducerHeartbeatTime, 0, "Producer heartbeat time", DataType::kUnsigned16, Access::kReadWrite,
          config_.heartbeat_ms);
  od_.add(canopen::od::kIdentityObject, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 4);
  od_.add(canopen::od::kIdentityObject, 1, "Vendor-ID", DataType::kUnsigned32, Access::kReadOnly,
          0x4A4F554C);  // "JOUL"
  od_.add(canopen::od::kIdentityObject, 2, "Product code", DataType::kUnsigned32, Access::kReadOnly, 0x00000402);
  od_.add(canopen::od::kIdentityObject, 3, "Revision number", DataType::kUnsigned32, Access::kReadOnly, 0x00010000);
  od_.add(canopen::od::kIdentityObject, 4, "Serial number", DataType::kUnsigned32, Access::kReadOnly, config_.serial);
}

// The CiA 402 state machine: error code, heartbeat consumer, controlword, statusword, modes, the
// quick stop and what losing the master does.
void VirtualDrive::add_device_control() {
  od_.add(dod::kErrorCode, 0, "Error code", DataType::kUnsigned16, Access::kReadOnly, 0, true);
  // Heartbeat consumer: one entry, node id in bits 16-23 and the time in ms in bits 0-15.
  od_.add(canopen::od::kConsumerHeartbeatTime, 0, "Highest sub-index supported", DataType::kUnsigned8,
          Access::kReadOnly, 1);
  auto& consumer = od_.add(canopen::od::kConsumerHeartbeatTime, 1, "Consumer heartbeat time", DataType::kUnsigned32,
                           Access::kReadWrite, 0);
  consumer.on_write = [this](const ObjectEntry& e) -> std::error_code {
    const std::uint32_t v = load_le32(e.value);
    const unsigned node = (v >> 16) & 0xFF;
    if ((v >> 24) != 0 || (node == 0 && (v & 0xFFFF) != 0) || node > 127) return SdoAbort::kInvalidValue;
    master_armed_ = master_lost_ = false;
    return {};
  };
  // What losing the master does (CiA 402): 0 nothing, 1 fault, 2 disable voltage, 3 quick stop.
  auto& abort = od_.add(dod::kAbortConnectionOptionCode, 0, "Abort connection option code", DataType::kInteger16,
                        Access::kReadWrite, 1);
  abort.min = 0;
  abort.max = 3;
  auto& cw = od_.add(dod::kControlword, 0, "Controlword", DataType::kUnsigned16, Access::kReadWriteWrite, 0, true);
  cw.on_write = [this](const ObjectEntry& e) -> std::error_code {
    last_controlword_ = static_cast<std::uint16_t>(e.value[0] | e.value[1] << 8);
    controlword_seen_ = true;
    return {};
  };
  auto& sw = od_.add(dod::kStatusword, 0, "Statusword", DataType::kUnsigned16, Access::kReadOnly, 0, true);
  sw.on_read = [this](ObjectEntry& e) {
    std::uint16_t other = statusword::kRemote;
    const auto display = static_cast<drives::Mode>(od_.get_int(dod::kModesOfOperationDisplay, 0));
    const bool pp = display == drives::Mode::kProfilePosition;
    const bool at_rest = std::abs(motor().velocity_rad_s()) < 0.05;
    const bool settled = std::abs(servo_.following_error_rad()) < 0.01 && at_rest;
    if (display == drives::Mode::kHoming) {
      other |= homing_.statusword_bits(at_rest && !homing_moving_);
    } else if (settled && (!pp || pp_.at_target())) {
      other |= statusword::kTargetReached;
    }
    if (pp && pp_.setpoint_acknowledged()) other |= statusword::kSetpointAcknowledge;
    const std::uint16_t w =
        config_.statusword_after_controlword && !controlword_seen_ ? 0 : slave_statusword(state_, other);
    e.value = {static_cast<std::uint8_t>(w), static_cast<std::uint8_t>(w >> 8)};
  };
  od_.add(dod::kQuickStopOptionCode, 0, "Quick stop option code", DataType::kInteger16, Access::kReadWrite, 2);
  auto& mode =
      od_.add(dod::kModesOfOperation, 0, "Modes of operation", DataType::kInteger8, Access::kReadWrite, 8, true);
  mode.on_write = [this](const ObjectEntry& e) -> std::error_code {
    const auto m = static_cast<std::int8_t>(e.value[0]);
    // The modes this model runs, as far as 0x6502 (an EDS's, say) offers them.
    const auto bits = static_cast<std::uint32_t>(od_.get_int(dod::kSupportedDriveModes, 0));
    if (!offered(m) || (bits & supported_mode_bit(static_cast<Mode>(m))) == 0) return SdoAbort::kInvalidValue;
    od_.set_int(dod::kModesOfOperationDisplay, 0, m);
    return {};
  };
  od_.add(dod::kModesOfOperationDisplay, 0, "Modes of operation display", DataType::kInteger8, Access::kReadOnly, 8,
          true);
}

// What the drive measures: position, velocity, torque and current (and its period mean).
void VirtualDrive::add_feedback() {
  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  auto& pos =
      od_.add(dod::kPositionActualValue, 0, "Position actual value", DataType::kInteger32, Access::kReadOnly, 0, true);
  pos.on_read = [this, inc_per_rad](ObjectEntry& e) {
    const auto v =
        static_cast<std::uint32_t>(static_cast<std::int32_t>(std::floor(reported_position_rad() * inc_per_rad)));
    e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
               static_cast<std::uint8_t>(v >> 24)};
  };
  od_.add(dod::kFollowingErrorWindow, 0, "Following error window", DataType::kUnsigned32, Access::kReadWrite,
          static_cast<std::int64_t>(config_.following_error_window_rad * inc_per_rad));
  od_.add(dod::kFollowingErrorTimeOut, 0, "Following error time out", DataType::kUnsigned16, Access::kReadWrite,
          config_.following_error_timeout.count());
  auto& vel =
      od_.add(dod::kVelocityActualValue, 0, "Velocity actual value", DataType::kInteger32, Access::kReadOnly, 0, true);
  vel.on_read = [this, inc_per_rad](ObjectEntry& e) {
    const auto v =
        static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(motor().velocity_rad_s() * inc_per_rad)));
    e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
               static_cast<std::uint8_t>(v >> 24)};
  };
  od_.add(dod::kMotorRatedCurrent, 0, "Motor rated current", DataType::kUnsigned32, Access::kReadWrite,
          std::lround(config_.rated_current_a * 1000.0));
  od_.add(dod::kMotorRatedTorque, 0, "Motor rated torque", DataType::kUnsigned32, Access::kReadWrite,
          std::lround(config_.rated_torque_nm * 1000.0));
  auto per_mille = [](ObjectEntry& e, double value, double rated) {
    const double pm = std::clamp(std::round(value / rated * 1000.0), -32768.0, 32767.0);
    const auto v = static_cast<std::uint16_t>(static_cast<std::int16_t>(pm));
    e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8)};
  };
  auto& torque =
      od_.add(dod::kTorqueActualValue, 0, "Torque actual value", DataType::kInteger16, Access::kReadOnly, 0, true);
  // Per mille of the rating the drive shows (0x6075, 0x6076), or its own where it does not.
  auto rated = [this](std::uint16_t index, double own) {
    return od_.has_index(index) ? static_cast<double>(od_.get_int(index, 0)) / 1000.0 : own;
  };
  torque.on_read = [this, per_mille, rated](ObjectEntry& e) {
    per_mille(e, motor().torque_nm(), rated(dod::kMotorRatedTorque, config_.rated_torque_nm));
  };
  auto& current =
      od_.add(dod::kCurrentActualValue, 0, "Current actual value", DataType::kInteger16, Access::kReadOnly, 0, true);
  current.on_read = [this, per_mille, rated](ObjectEntry& e) {
    per_mille(e, motor().current_a(), rated(dod::kMotorRatedCurrent, config_.rated_current_a));
  };
  // A vendor object as drives with an averaging current measurement offer it (e.g. an "averaged
  // current actual value" in mA): the current's mean over the last SYNC period, INTEGER32 mA.
  auto& mean = od_.add(kCurrentMeanObject, 0, "Current actual value averaged over the SYNC period (mA)",
                       DataType::kInteger32, Access::kReadOnly, 0, true);
  mean.on_read = [this](ObjectEntry& e) {
    const auto v = static_cast<std::uint32_t>(
        static_cast<std::int32_t>(std::clamp(std::round(mean_current_a_ * 1000.0), -2e9, 2e9)));
    e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
               static_cast<std::uint8_t>(v >> 24)};
  };
}

// Targets, limits, profile parameters, the encoder, the interpolation period and the modes.
void VirtualDrive::add_motion() {
  od_.add(dod::kDcLinkCircuitVoltage, 0, "DC link circuit voltage", DataType::kUnsigned32, Access::kReadOnly, 48000,
          true);
  od_.add(dod::kTargetPosition, 0, "Target position", DataType::kInteger32, Access::kReadWriteWrite, 0, true);
  od_.add(dod::kSoftwarePositionLimit, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 2);
  od_.add(dod::kSoftwarePositionLimit, 1, "Min position limit", DataType::kInteger32, Access::kReadWrite, INT32_MIN);
  od_.add(dod::kSoftwarePositionLimit, 2, "Max position limit", DataType::kInteger32, Access::kReadWrite, INT32_MAX);
  od_.add(dod::kProfileVelocity, 0, "Profile velocity", DataType::kUnsigned32, Access::kReadWrite, 40000);
  od_.add(dod::kProfileAcceleration, 0, "Profile acceleration", DataType::kUnsigned32, Access::kReadWrite, 400000);
  od_.add(dod::kProfileDeceleration, 0, "Profile deceleration", DataType::kUnsigned32, Access::kReadWrite, 400000);
  od_.add(dod::kQuickStopDeceleration, 0, "Quick stop deceleration", DataType::kUnsigned32, Access::kReadWrite, 800000);
  // The profile generator's ramps: linear, or jerk-limited at profile jerk 1 (this model uses it
  // for every ramp; 2 to 4 are there for a master that writes them all).
  auto& type = od_.add(dod::kMotionProfileType, 0, "Motion profile type", DataType::kInteger16, Access::kReadWrite,
                       motion_profile_type::kLinearRamp);
  type.on_write = [](const ObjectEntry& e) -> std::error_code {
    const auto t = static_cast<std::int16_t>(e.value[0] | e.value[1] << 8);
    if (t != motion_profile_type::kLinearRamp && t != motion_profile_type::kJerkLimitedRamp)
      return SdoAbort::kInvalidValue;
    return {};
  };
  od_.add(dod::kProfileJerk, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 4);
  for (std::uint8_t sub = 1; sub <= 4; ++sub) {
    od_.add(dod::kProfileJerk, sub, "Profile jerk " + std::to_string(sub), DataType::kUnsigned32, Access::kReadWrite,
            40000000);
  }
  od_.add(dod::kDigitalOutputs, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 2);
  od_.add(dod::kDigitalOutputs, 1, "Physical outputs", DataType::kUnsigned32, Access::kReadWrite, 0);
  od_.add(dod::kDigitalOutputs, 2, "Bit mask", DataType::kUnsigned32, Access::kReadWrite, 0);
  od_.add(dod::kPositionEncoderResolution, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly,
          2);
  od_.add(dod::kPositionEncoderResolution, 1, "Encoder increments", DataType::kUnsigned32, Access::kReadOnly,
          std::lround(config_.increments_per_revolution));
  od_.add(dod::kPositionEncoderResolution, 2, "Motor revolutions", DataType::kUnsigned32, Access::kReadOnly, 1);
  od_.add(dod::kInterpolationTimePeriod, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 2);
  od_.add(dod::kInterpolationTimePeriod, 1, "Interpolation time period value", DataType::kUnsigned8, Access::kReadWrite,
          1);
  auto& idx = od_.add(dod::kInterpolationTimePeriod, 2, "Interpolation time index", DataType::kInteger8,
                      Access::kReadWrite, -3);
  idx.min = -6;
  idx.max = 0;
  od_.add(dod::kTargetVelocity, 0, "Target velocity", DataType::kInteger32, Access::kReadWriteWrite, 0, true);
  od_.add(dod::kSupportedDriveModes, 0, "Supported drive modes", DataType::kUnsigned32, Access::kReadOnly,
          offered_mode_bits());
}

// Homing (mode 6): method, speeds, acceleration, offset and the switches.
void VirtualDrive::add_homing() {
  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  // Homing (mode 6): method, speeds (increments/s), acceleration (increments/s²), offset (increments).
  auto& method = od_.add(dod::kHomingMethod, 0, "Homing method", DataType::kInteger8, Access::kReadWrite, 37);
  method.on_write = [](const ObjectEntry& e) -> std::error_code {
    return homing_method_supported(static_cast<std::int8_t>(e.value[0])) ? std::error_code()
                                                                         : std::error_code(SdoAbort::kInvalidValue);
  };
  od_.add(dod::kHomingSpeeds, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 2);
  od_.add(dod::kHomingSpeeds, 1, "Speed during search for switch", DataType::kUnsigned32, Access::kReadWrite,
          std::lround(inc_per_rad * 2.0));
  od_.add(dod::kHomingSpeeds, 2, "Speed during search for zero", DataType::kUnsigned32, Access::kReadWrite,
          std::lround(inc_per_rad * 0.5));
  od_.add(dod::kHomingAcceleration, 0, "Homing acceleration", DataType::kUnsigned32, Access::kReadWrite,
          std::lround(inc_per_rad * 20.0));
  od_.add(dod::kHomeOffset, 0, "Home offset", DataType::kInteger32, Access::kReadWrite, 0);
  auto& inputs = od_.add(dod::kDigitalInputs, 0, "Digital inputs", DataType::kUnsigned32, Access::kReadOnly, 0, true);
  inputs.on_read = [this](ObjectEntry& e) {
    const std::uint32_t v = digital_inputs(config_.switches, motor().position_rad());
    e.value = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
               static_cast<std::uint8_t>(v >> 24)};
  };
}

// The truth for tests and the demo (0x2000...): the motor's energy integrals, the SYNCs received
// and their reset. jouled never reads these.
void VirtualDrive::add_truth() {
  od_.add(0x2000, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 8);
  const char* energy_names[] = {
      "Copper loss",    "Mechanical work",       "Electrical energy",     "Electrical energy without regeneration",
      "Kinetic energy", "Viscous friction loss", "Coulomb friction loss", "Load work"};
  for (std::uint8_t s = 1; s <= 8; ++s) {
    auto& e = od_.add(real64_entry(0x2000, s, energy_names[s - 1]));
    e.on_read = [this, s](ObjectEntry& entry) {
      const MotorEnergy& m = motor().energy();
      const double values[] = {m.copper_j,          m.mechanical_j, m.electrical_j, m.electrical_noregen_j,
                               motor().kinetic_j(), m.viscous_j,    m.coulomb_j,    m.load_j};
      store_real64(entry, values[s - 1]);
    };
  }
  od_.add(0x2003, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 10);
  for (std::uint8_t s = 1; s <= 9; ++s) {
    auto& e = od_.add(real64_entry(0x2003, s, s <= 8 ? energy_names[s - 1] : "Move duration"));
    e.on_read = [this, s](ObjectEntry& entry) {
      const MoveTruth t = move_truth();
      const MotorEnergy& m = t.energy;
      const double values[] = {m.copper_j,         m.mechanical_j, m.electrical_j, m.electrical_noregen_j,
                               t.kinetic_change_j, m.viscous_j,    m.coulomb_j,    m.load_j,
                               t.duration_s};
      store_real64(entry, values[s - 1]);
    };
  }
  auto& moves = od_.add(0x2003, 10, "Moves", DataType::kUnsigned32, Access::kReadOnly, 0);
  moves.on_read = [this](ObjectEntry& entry) { store_u32(entry, move_truth().moves); };
  // The battery's truth at chosen efficiencies (tests set them): what a supply gives the motor,
  // motoring power over η_m and braking power back at η_r, each instant, since power-on and over
  // the last move. The efficiencies are this object's, not the drive's: jouled never reads them.
  od_.add(0x2005, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 4);
  for (std::uint8_t s = 1; s <= 2; ++s) {
    ObjectEntry e = real64_entry(0x2005, s, s == 1 ? "Regeneration efficiency" : "Motoring efficiency");
    e.access = Access::kReadWrite;
    store_real64(e, 1.0);
    auto& added = od_.add(std::move(e));
    added.on_write = [](const ObjectEntry& w) -> std::error_code {
      const double v = load_real64(w);
      const bool motoring = w.sub == 2;
      if (!(v >= 0.0 && v <= 1.0) || (motoring && !(v > 0.0))) return SdoAbort::kInvalidValue;
      return {};
    };
  }
  for (std::uint8_t s = 3; s <= 4; ++s) {
    auto& e = od_.add(real64_entry(0x2005, s, s == 3 ? "Battery energy" : "Battery energy of the last move"));
    e.on_read = [this, s](ObjectEntry& entry) {
      auto real = [this](std::uint8_t sub) { return load_real64(*od_.find(0x2005, sub)); };
      const MotorEnergy& m = s == 3 ? motor().energy() : move_truth().energy;
      store_real64(entry, m.electrical_noregen_j / real(2) + real(1) * (m.electrical_j - m.electrical_noregen_j));
    };
  }
  // The shared supply's truth (dc_link.hpp), on every drive of the link: its efficiencies and
  // brake resistor (tests set them; written on one drive, every drive of the link has them), the
  // supply's energy since power-on, what the bus drew, gave back and burnt, and its drives.
  if (const std::shared_ptr<DcLink> link = config_.dc_link) {
    od_.add(0x2006, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 8);
    for (std::uint8_t s = 1; s <= 2; ++s) {
      ObjectEntry e =
          real64_entry(0x2006, s, s == 1 ? "DC link regeneration efficiency" : "DC link motoring efficiency");
      e.access = Access::kReadWrite;
      auto& added = od_.add(std::move(e));
      added.on_read = [link, s](ObjectEntry& entry) {
        store_real64(entry, s == 1 ? link->regen_efficiency() : link->motoring_efficiency());
      };
      added.on_write = [link, s](const ObjectEntry& w) -> std::error_code {
        const double v = load_real64(w);
        if (!(v >= 0.0 && v <= 1.0) || (s == 2 && !(v > 0.0))) return SdoAbort::kInvalidValue;
        if (s == 1)
          link->set_regen_efficiency(v);
        else
          link->set_motoring_efficiency(v);
        return {};
      };
    }
    auto& resistor = od_.add(0x2006, 3, "DC link brake resistor", DataType::kUnsigned8, Access::kReadWrite,
                             link->brake_resistor() ? 1 : 0);
    resistor.on_read = [link](ObjectEntry& entry) { entry.value[0] = link->brake_resistor() ? 1 : 0; };
    resistor.on_write = [link](const ObjectEntry& w) -> std::error_code {
      if (w.value[0] > 1) return SdoAbort::kInvalidValue;
      link->set_brake_resistor(w.value[0] == 1);
      return {};
    };
    const char* names[] = {"DC link supply energy", "DC link energy drawn", "DC link energy returned",
                           "DC link energy burnt"};
    for (std::uint8_t s = 4; s <= 7; ++s) {
      auto& e = od_.add(real64_entry(0x2006, s, names[s - 4]));
      e.on_read = [link, s](ObjectEntry& entry) {
        const DcLinkTotals t = link->totals();
        const double values[] = {t.battery_j, t.drawn_j, t.returned_j, t.burnt_j};
        store_real64(entry, values[s - 4]);
      };
    }
    auto& members = od_.add(0x2006, 8, "DC link drives", DataType::kUnsigned8, Access::kReadOnly, 0);
    members.on_read = [link](ObjectEntry& entry) { entry.value[0] = static_cast<std::uint8_t>(link->members()); };
  }
  // Profile position: the SYNC count at which the generator took its last new set-point (bit 4's
  // edge), for tests of axes that must start together.
  auto& taken = od_.add(0x2004, 0, "SYNC of the last set-point taken", DataType::kUnsigned32, Access::kReadOnly, 0);
  taken.on_read = [this](ObjectEntry& entry) { store_u32(entry, static_cast<std::uint32_t>(setpoint_sync_)); };
  auto& syncs = od_.add(0x2002, 0, "SYNCs received", DataType::kUnsigned32, Access::kReadOnly, 0);
  syncs.on_read = [this](ObjectEntry& entry) { store_u32(entry, static_cast<std::uint32_t>(syncs_received_)); };
  auto& reset = od_.add(0x2001, 0, "Reset energy", DataType::kUnsigned8, Access::kWriteOnly, 0);
  reset.on_write = [this](const ObjectEntry& e) -> std::error_code {
    if (e.value[0] != 1) return SdoAbort::kInvalidValue;
    servo_.motor().reset_energy();
    return {};
  };
}

// 0x2200: one read-write object of every CiA 301 type, for commissioning tools and their tests.
void VirtualDrive::add_type_tests() {
  // 0x2200: one read-write object of every CiA 301 type, for commissioning tools and their tests.
  od_.add(0x2200, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 12);
  const std::pair<DataType, const char*> types[] = {{DataType::kUnsigned8, "u8"},   {DataType::kUnsigned16, "u16"},
                                                    {DataType::kUnsigned32, "u32"}, {DataType::kUnsigned64, "u64"},
                                                    {DataType::kInteger8, "i8"},    {DataType::kInteger16, "i16"},
                                                    {DataType::kInteger32, "i32"},  {DataType::kInteger64, "i64"},
                                                    {DataType::kReal32, "f32"},     {DataType::kReal64, "f64"}};
  std::uint8_t sub = 1;
  auto test_entry = [](std::uint8_t s, std::string name, DataType type) {
    ObjectEntry e;
    e.index = 0x2200;
    e.sub = s;
    e.name = std::move(name);
    e.type = type;
    e.access = Access::kReadWrite;
    if (const auto bits = bit_size(type)) e.value.assign(*bits / 8, 0);
    return e;
  };
  for (const auto& [type, label] : types) od_.add(test_entry(sub++, std::string("Test ") + label, type));
  od_.add(test_entry(11, "Test string", DataType::kVisibleString));
  ObjectEntry domain = test_entry(12, "Test domain (up to 64 KiB)", DataType::kDomain);
  domain.on_write = [](const ObjectEntry& e) -> std::error_code {
    return e.value.size() <= 65536 ? std::error_code() : std::error_code(SdoAbort::kLengthTooHigh);
  };
  od_.add(std::move(domain));
}

// 0x2100: faults a test injects (heartbeat off, silence, a fault, ignored RPDOs, SDO delay).
void VirtualDrive::add_fault_injection() {
  od_.add(0x2100, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 5);
  auto& hb = od_.add(0x2100, 1, "Heartbeat enabled", DataType::kUnsigned8, Access::kReadWrite, 1);
  hb.on_write = [this](const ObjectEntry& e) -> std::error_code {
    nmt_.set_heartbeat_enabled(e.value[0] != 0);
    return {};
  };
  auto& silent = od_.add(0x2100, 2, "Silent", DataType::kUnsigned8, Access::kReadWrite, 0);
  silent.on_write = [this](const ObjectEntry& e) -> std::error_code {
    const bool s = e.value[0] != 0;
    nmt_.set_silent(s);
    emcy_.set_silent(s);
    sdo_bus_.silent = s;
    return {};
  };
  auto& fault = od_.add(0x2100, 3, "Raise fault", DataType::kUnsigned16, Access::kWriteOnly, 0);
  fault.on_write = [this](const ObjectEntry& e) -> std::error_code {
    raise_fault(static_cast<std::uint16_t>(e.value[0] | e.value[1] << 8), sdo_bus_.now);
    return {};
  };
  auto& ignore = od_.add(0x2100, 4, "Ignore RPDOs for cycles", DataType::kUnsigned32, Access::kWriteOnly, 0);
  ignore.on_write = [this](const ObjectEntry& e) -> std::error_code {
    pdo_.ignore_rpdos_for(load_le32(e.value));
    return {};
  };
  auto& delay = od_.add(0x2100, 5, "SDO response delay ms", DataType::kUnsigned16, Access::kReadWrite, 0);
  delay.on_write = [this](const ObjectEntry& e) -> std::error_code {
    sdo_bus_.delay = std::chrono::milliseconds{e.value[0] | e.value[1] << 8};
    return {};
  };
}

}  // namespace joule::vdrive

namespace joule::vdrive {

namespace {
bool kept_without_eds(std::uint16_t index) noexcept {
  return (index >= 0x2000 && index <= 0x2006) || index == 0x2100;  // the truth and the test controls
}
bool from_eds_defaults(std::uint16_t index) noexcept {
  return index == canopen::od::kDeviceType || index == canopen::od::kIdentityObject ||
         index == dod::kSupportedDriveModes || index == dod::kQuickStopOptionCode ||
         (index >= canopen::od::kRpdoCommunicationBase && index < canopen::od::kTpdoMappingBase + 0x200);
}
}  // namespace

void VirtualDrive::take_from_eds(const std::string& path) {
  const canopen::Eds eds = canopen::Eds::load(path);  // throws EdsError with the file and line
  auto in_eds = [&](std::uint16_t index) { return eds.find(index, 0) != nullptr || eds.find(index, 1) != nullptr; };
  std::vector<std::uint16_t> indices;
  od_.for_each([&](const ObjectEntry& e, const std::vector<std::uint8_t>&) {
    if (indices.empty() || indices.back() != e.index) indices.push_back(e.index);
  });
  for (const std::uint16_t index : indices) {
    if (!kept_without_eds(index) && !in_eds(index)) od_.remove(index);
  }
  auto encode = [](canopen::DataType type, std::int64_t v) {
    const unsigned bytes = canopen::bit_size(type).value_or(32) / 8;
    std::vector<std::uint8_t> out(bytes);
    for (unsigned i = 0; i < bytes; ++i) out[i] = static_cast<std::uint8_t>(static_cast<std::uint64_t>(v) >> (8 * i));
    return out;
  };
  for (unsigned index = 0x1000; index <= 0x9FFF; ++index) {
    for (unsigned sub = 0; sub < 256; ++sub) {
      const canopen::EdsObject* o = eds.find(static_cast<std::uint16_t>(index), static_cast<std::uint8_t>(sub));
      if (o == nullptr) continue;
      const bool integer = canopen::bit_size(o->type).has_value() && o->type != canopen::DataType::kReal32 &&
                           o->type != canopen::DataType::kReal64;
      std::optional<std::int64_t> value;
      if (integer && !o->default_value.empty()) {
        try {
          value = canopen::evaluate_eds_value(o->default_value, config_.node);
        } catch (const canopen::EdsError&) {}
      }
      ObjectEntry* e = od_.find(static_cast<std::uint16_t>(index), static_cast<std::uint8_t>(sub));
      if (e == nullptr) {
        // What only the EDS has (supported homing methods, say): readable, with its default.
        if (!value || (index >= 0x2000 && index < 0x6000)) continue;
        ObjectEntry added;
        added.index = static_cast<std::uint16_t>(index);
        added.sub = static_cast<std::uint8_t>(sub);
        added.name = o->name;
        added.type = o->type;
        added.access = o->access;
        added.pdo_mappable = o->pdo_mappable;
        added.value = encode(o->type, *value);
        od_.add(std::move(added));
        continue;
      }
      e->access = o->access;
      if (value && from_eds_defaults(static_cast<std::uint16_t>(index)) &&
          e->value.size() == encode(o->type, 0).size()) {
        e->value = encode(o->type, *value);
        od_.make_default(static_cast<std::uint16_t>(index), static_cast<std::uint8_t>(sub));
      }
    }
  }
}

}  // namespace joule::vdrive
