#include "joule/vdrive/virtual_drive.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>

#include <nlohmann/json.hpp>

#include "joule/canopen/little_endian.hpp"
#include "joule/vdrive/cia402_slave.hpp"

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

void store_real64(ObjectEntry& e, double v) {
  std::uint64_t raw = 0;
  std::memcpy(&raw, &v, 8);
  for (std::size_t i = 0; i < 8; ++i) e.value[i] = static_cast<std::uint8_t>(raw >> (8 * i));
}

}  // namespace

std::error_code VirtualDrive::DelayBus::send(const Frame& frame) noexcept {
  if (silent) return {};
  if (delay.count() == 0) return inner_.send(frame);
  try {
    queue_.emplace_back(now + delay, frame);
  } catch (...) {
    return std::make_error_code(std::errc::not_enough_memory);
  }
  return {};
}

void VirtualDrive::DelayBus::flush(TimePoint t) {
  while (!queue_.empty() && queue_.front().first <= t) {
    if (!silent) (void)inner_.send(queue_.front().second);
    queue_.pop_front();
  }
}

VirtualDrive::VirtualDrive(Bus& bus, const VirtualDriveConfig& config)
    : config_(config),
      bus_(bus),
      sdo_bus_(bus),
      sdo_(sdo_bus_, config.node, od_),
      nmt_(bus, config.node, od_),
      pdo_(bus, config.node, od_),
      emcy_(bus, config.node, od_),
      servo_(config.motor, config.tuning),
      homing_(config.switches) {
  build_dictionary();
  for (const std::uint16_t index : config_.hidden_objects) od_.remove(index);
  nmt_.on_reset = [this](NmtCommand c) {
    if (c == NmtCommand::kResetNode) {
      state_ = State::kSwitchOnDisabled;
      fault_ = false;
      homing_.reset();
      power_off();
    }
  };
  pdo_.on_error = [this](std::uint16_t code) { emcy_.raise(code, error_register::kCommunication, sdo_bus_.now); };
}

double VirtualDrive::period_s() const noexcept {
  const auto value = static_cast<double>(od_.get_int(dod::kInterpolationTimePeriod, 1));
  const auto index = static_cast<int>(od_.get_int(dod::kInterpolationTimePeriod, 2));
  const double p = value * std::pow(10.0, index);
  return p > 0.0 ? p : 1e-3;
}

void VirtualDrive::build_dictionary() {
  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  od_.add(canopen::od::kDeviceType, 0, "Device type", DataType::kUnsigned32, Access::kReadOnly, 0x00020192);
  od_.add(string_entry(canopen::od::kManufacturerDeviceName, "Manufacturer device name", config_.name));
  od_.add(string_entry(canopen::od::kManufacturerHardwareVersion, "Manufacturer hardware version", "virtual"));
  od_.add(string_entry(canopen::od::kManufacturerSoftwareVersion, "Manufacturer software version", "joule 0.1"));
  od_.add(canopen::od::kProducerHeartbeatTime, 0, "Producer heartbeat time", DataType::kUnsigned16, Access::kReadWrite,
          0);
  od_.add(canopen::od::kIdentityObject, 0, "Highest sub-index supported", DataType::kUnsigned8, Access::kReadOnly, 4);
  od_.add(canopen::od::kIdentityObject, 1, "Vendor-ID", DataType::kUnsigned32, Access::kReadOnly,
          0x4A4F554C);  // "JOUL"
  od_.add(canopen::od::kIdentityObject, 2, "Product code", DataType::kUnsigned32, Access::kReadOnly, 0x00000402);
  od_.add(canopen::od::kIdentityObject, 3, "Revision number", DataType::kUnsigned32, Access::kReadOnly, 0x00010000);
  od_.add(canopen::od::kIdentityObject, 4, "Serial number", DataType::kUnsigned32, Access::kReadOnly, config_.serial);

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
    } else if (settled && (!pp || pp_position_ == pp_target_)) {
      other |= statusword::kTargetReached;
    }
    if (pp && setpoint_ack_) other |= statusword::kSetpointAcknowledge;
    const std::uint16_t w =
        config_.statusword_after_controlword && !controlword_seen_ ? 0 : slave_statusword(state_, other);
    e.value = {static_cast<std::uint8_t>(w), static_cast<std::uint8_t>(w >> 8)};
  };
  od_.add(dod::kQuickStopOptionCode, 0, "Quick stop option code", DataType::kInteger16, Access::kReadWrite, 2);
  auto& mode =
      od_.add(dod::kModesOfOperation, 0, "Modes of operation", DataType::kInteger8, Access::kReadWrite, 8, true);
  mode.on_write = [this](const ObjectEntry& e) -> std::error_code {
    const auto m = static_cast<std::int8_t>(e.value[0]);
    if (m != 1 && m != 3 && m != 6 && m != 8 && m != 9) return SdoAbort::kInvalidValue;
    od_.set_int(dod::kModesOfOperationDisplay, 0, m);
    return {};
  };
  od_.add(dod::kModesOfOperationDisplay, 0, "Modes of operation display", DataType::kInteger8, Access::kReadOnly, 8,
          true);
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
  torque.on_read = [this, per_mille](ObjectEntry& e) {
    const double rated = od_.has_index(dod::kMotorRatedTorque)
                             ? static_cast<double>(od_.get_int(dod::kMotorRatedTorque, 0)) / 1000.0
                             : config_.rated_torque_nm;
    per_mille(e, motor().torque_nm(), rated);
  };
  auto& current =
      od_.add(dod::kCurrentActualValue, 0, "Current actual value", DataType::kInteger16, Access::kReadOnly, 0, true);
  current.on_read = [this, per_mille](ObjectEntry& e) {
    // Per mille of the rated current: 0x6075, or the drive's own rating where it does not show it.
    const double rated = od_.has_index(dod::kMotorRatedCurrent)
                             ? static_cast<double>(od_.get_int(dod::kMotorRatedCurrent, 0)) / 1000.0
                             : config_.rated_current_a;
    per_mille(e, motor().current_a(), rated);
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
          supported_mode_bit(Mode::kProfilePosition) | supported_mode_bit(Mode::kProfileVelocity) |
              supported_mode_bit(Mode::kHoming) | supported_mode_bit(Mode::kCyclicSynchronousPosition) |
              supported_mode_bit(Mode::kCyclicSynchronousVelocity));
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
  auto& syncs = od_.add(0x2002, 0, "SYNCs received", DataType::kUnsigned32, Access::kReadOnly, 0);
  syncs.on_read = [this](ObjectEntry& entry) {
    const auto n = static_cast<std::uint32_t>(syncs_received_);
    entry.value = {static_cast<std::uint8_t>(n), static_cast<std::uint8_t>(n >> 8), static_cast<std::uint8_t>(n >> 16),
                   static_cast<std::uint8_t>(n >> 24)};
  };
  auto& reset = od_.add(0x2001, 0, "Reset energy", DataType::kUnsigned8, Access::kWriteOnly, 0);
  reset.on_write = [this](const ObjectEntry& e) -> std::error_code {
    if (e.value[0] != 1) return SdoAbort::kInvalidValue;
    servo_.motor().reset_energy();
    return {};
  };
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

void VirtualDrive::boot(TimePoint now) {
  sdo_bus_.now = now;
  state_ = State::kSwitchOnDisabled;  // transition 1: the virtual drive's self-test is instant
  nmt_.boot(now);
}

void VirtualDrive::raise_fault(std::uint16_t code, TimePoint now) {
  if (fault_) return;
  fault_ = true;
  fault_code_ = code;
  od_.set_int(dod::kErrorCode, 0, code);
  const std::uint8_t reg = (code & 0xF000) == 0x2000 ? error_register::kCurrent : error_register::kDeviceProfile;
  emcy_.raise(code, reg, now);
}

void VirtualDrive::on_frame(const Frame& frame, TimePoint now) {
  sdo_bus_.now = now;
  if (sdo_bus_.silent) return;  // a crashed node hears nothing
  if (config_.real_time) advance_to(now);
  const unsigned master = heartbeat_consumer().node;
  if (master != 0 && frame.kind() == canopen::FrameKind::kData && frame.id() == 0x700U + master && frame.dlc() >= 1) {
    master_heard_ = now;
    master_armed_ = true;
    if (master_lost_) {
      master_lost_ = false;
      emcy_.clear(now);
    }
  }
  if (sdo_.on_frame(frame, now)) return;
  if (nmt_.on_frame(frame, now)) return;
  if (frame.id() == cob::kSync && frame.kind() == FrameKind::kData) ++syncs_received_;
  if (config_.real_time && frame.id() == cob::kSync && nmt_.state() == NmtState::kOperational) {
    // The mean current of the period that this SYNC ends, for the TPDO it triggers.
    if (current_steps_ > 0) mean_current_a_ = current_sum_ / current_steps_;
    current_sum_ = 0.0;
    current_steps_ = 0;
  }
  const bool operational = nmt_.state() == NmtState::kOperational;
  if (pdo_.on_frame(frame, now, operational) && frame.id() == cob::kSync) step_sync(now);
}

void VirtualDrive::step_sync(TimePoint now) {
  const double T = period_s();
  SlaveEvents e;
  e.fault = fault_;
  e.fault_reaction_done = state_ == State::kFaultReactionActive;
  e.quick_stop_done = state_ == State::kQuickStopActive && std::abs(motor().velocity_rad_s()) < 1e-3;
  e.quick_stop_option = static_cast<std::int16_t>(od_.get_int(dod::kQuickStopOptionCode, 0));
  const bool bit7 = (last_controlword_ & 0x80) != 0;
  e.fault_reset_edge = bit7 && !prev_bit7_;
  prev_bit7_ = bit7;
  if (state_ == State::kFault && e.fault_reset_edge) {
    fault_ = false;  // the fault is cleared by the reset (injected faults do not persist)
    e.fault = false;
    od_.set_int(dod::kErrorCode, 0, 0);
    emcy_.clear(now);
  }
  state_ = slave_next_state(state_, last_controlword_, e);

  const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
  const auto mode = static_cast<drives::Mode>(od_.get_int(dod::kModesOfOperationDisplay, 0));
  if (state_ != State::kOperationEnabled && homing_.active()) {
    homing_.reset();  // leaving Operation Enabled interrupts a homing
    homing_moving_ = false;
  }
  if (state_ == State::kOperationEnabled) {
    // A new mode starts from where the motor is, at rest; homing starts afresh in its mode.
    const bool mode_changed = was_enabled_ && mode != active_mode_;
    if (!was_enabled_ || power_off_at_s_ >= 0.0 || mode_changed) servo_.hold();
    if (mode_changed || !was_enabled_) {
      homing_.reset();
      homing_moving_ = false;
      prev_home_bit4_ = (last_controlword_ & controlword::kHomingOperationStart) != 0;
    }
    active_mode_ = mode;
    power_off_at_s_ = -1.0;
    was_enabled_ = true;
    if (mode == drives::Mode::kHoming) {
      step_homing(last_controlword_);
    } else if (mode == drives::Mode::kCyclicSynchronousPosition) {
      servo_.set_position_target(static_cast<double>(od_.get_int(dod::kTargetPosition, 0)) / inc_per_rad + origin_rad_,
                                 T);
    } else if (mode == drives::Mode::kCyclicSynchronousVelocity) {
      servo_.set_velocity_target(static_cast<double>(od_.get_int(dod::kTargetVelocity, 0)) / inc_per_rad, T);
    } else if (mode == drives::Mode::kProfileVelocity) {  // pv: ramp to the target with the profile acceleration
      const double target = static_cast<double>(od_.get_int(dod::kTargetVelocity, 0)) / inc_per_rad;
      const double a = static_cast<double>(od_.get_int(dod::kProfileAcceleration, 0)) / inc_per_rad;
      pv_velocity_ += std::clamp(target - pv_velocity_, -a * T, a * T);
      servo_.set_velocity_target(pv_velocity_);
    } else if (mode ==
               drives::Mode::kProfilePosition) {  // pp: new setpoint on the rising edge of bit 4, trapezoid to it
      const bool bit4 = (last_controlword_ & 0x10) != 0;
      if (bit4 && !prev_bit4_) {
        pp_target_ = static_cast<double>(od_.get_int(dod::kTargetPosition, 0)) / inc_per_rad;
        pp_target_ += (last_controlword_ & controlword::kRelative) != 0 ? pp_position_ : origin_rad_;
        pp_velocity_ = 0.0;
        setpoint_ack_ = true;
      }
      if (!bit4) setpoint_ack_ = false;
      prev_bit4_ = bit4;
      const double vmax = static_cast<double>(od_.get_int(dod::kProfileVelocity, 0)) / inc_per_rad;
      const double amax = static_cast<double>(od_.get_int(dod::kProfileAcceleration, 0)) / inc_per_rad;
      const double left = pp_target_ - pp_position_;
      const double dir = left >= 0 ? 1.0 : -1.0;
      const double stop_v = std::sqrt(2.0 * amax * std::abs(left));  // the speed from which it can still stop
      const double want = dir * std::min(vmax, stop_v);
      pp_velocity_ += std::clamp(want - pp_velocity_, -amax * T, amax * T);
      if (std::abs(left) <= std::abs(pp_velocity_) * T) {
        pp_position_ = pp_target_;
        pp_velocity_ = 0.0;
      } else {
        pp_position_ += pp_velocity_ * T;
      }
      servo_.set_position_target(pp_position_, T);
    }
  } else if (state_ == State::kQuickStopActive) {
    const double a = static_cast<double>(od_.get_int(dod::kQuickStopDeceleration, 0)) / inc_per_rad;
    const double v = motor().velocity_rad_s();
    servo_.set_velocity_target(v - std::clamp(v, -a * T, a * T));
  } else {
    power_off();
    was_enabled_ = false;
    pv_velocity_ = 0.0;
  }
  if (state_ != State::kOperationEnabled ||
      mode != drives::Mode::kProfilePosition) {  // pp starts from where the motor is
    pp_position_ = motor().position_rad();
    pp_target_ = pp_position_;
  }
  if (!config_.real_time) {
    const int steps = static_cast<int>(std::clamp(std::round(T * config_.servo_rate_hz), 1.0, 1e5));
    current_sum_ = 0.0;
    current_steps_ = 0;
    servo_steps(steps, T / steps);
    mean_current_a_ = current_sum_ / steps;
  }
  time_s_ += T;

  // Following error: outside the window (0x6065) for longer than 0x6066 is a fault.
  if (state_ == State::kOperationEnabled &&
      (mode == drives::Mode::kCyclicSynchronousPosition || mode == drives::Mode::kProfilePosition)) {
    const double window = static_cast<double>(od_.get_int(dod::kFollowingErrorWindow, 0)) / inc_per_rad;
    if (std::abs(servo_.following_error_rad()) > window) {
      if (following_error_since_s_ < 0.0) following_error_since_s_ = time_s_;
      if (time_s_ - following_error_since_s_ >=
          static_cast<double>(od_.get_int(dod::kFollowingErrorTimeOut, 0)) / 1000.0) {
        raise_fault(0x8611, now);
      }
    } else {
      following_error_since_s_ = -1.0;
    }
  }
}

void VirtualDrive::power_off() {
  const BrakeConfig& b = config_.brake;
  if (b.torque_nm > 0.0 && b.power_off_delay.count() > 0 && servo_.enabled()) {
    // The drive manages its brake: it holds the motor where it is while the brake closes.
    if (power_off_at_s_ < 0.0) {
      servo_.hold();
      power_off_at_s_ = brake_clock_s_ + std::chrono::duration<double>(b.power_off_delay).count();
    }
    return;
  }
  servo_.release();
}

void VirtualDrive::update_brake(double dt) {
  const BrakeConfig& b = config_.brake;
  brake_clock_s_ += dt;
  if (power_off_at_s_ >= 0.0 && brake_clock_s_ >= power_off_at_s_) {
    servo_.release();
    power_off_at_s_ = -1.0;
  }
  if (b.torque_nm <= 0.0) return;
  const auto outputs = static_cast<std::uint32_t>(od_.get_int(dod::kDigitalOutputs, 1));
  const auto mask = static_cast<std::uint32_t>(od_.get_int(dod::kDigitalOutputs, 2));
  const bool set_brake = (outputs & mask & 1U) != 0;
  const bool controlled =
      power_off_at_s_ < 0.0 && (state_ == State::kOperationEnabled || state_ == State::kQuickStopActive);
  const bool release = servo_.enabled() && controlled && !set_brake;
  if (release != brake_release_command_) {
    brake_release_command_ = release;
    brake_switched_at_s_ = brake_clock_s_;
  }
  const double since = brake_clock_s_ - brake_switched_at_s_;
  const bool open = release ? since >= std::chrono::duration<double>(b.release).count()
                            : since < std::chrono::duration<double>(b.engage).count();
  servo_.motor().set_brake_torque(open ? 0.0 : b.torque_nm);
}

void VirtualDrive::step_homing(std::uint16_t cw) {
  const bool bit4 = (cw & controlword::kHomingOperationStart) != 0;
  const bool halt = (cw & controlword::kHalt) != 0;
  if (bit4 && !prev_home_bit4_ && !halt) {
    const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
    Homing::Parameters p;
    p.method = static_cast<int>(od_.get_int(dod::kHomingMethod, 0));
    p.speed_search_rad_s = static_cast<double>(od_.get_int(dod::kHomingSpeeds, 1)) / inc_per_rad;
    p.speed_zero_rad_s = static_cast<double>(od_.get_int(dod::kHomingSpeeds, 2)) / inc_per_rad;
    p.acceleration_rad_s2 = static_cast<double>(od_.get_int(dod::kHomingAcceleration, 0)) / inc_per_rad;
    homing_.start(p, motor().position_rad(), motor().velocity_rad_s());
    homing_moving_ = true;
  } else if (!bit4 || halt) {
    homing_.interrupt();
  }
  prev_home_bit4_ = bit4;
}

void VirtualDrive::servo_steps(int steps, double dt) {
  const bool homing = state_ == State::kOperationEnabled && active_mode_ == drives::Mode::kHoming;
  for (int s = 0; s < steps; ++s) {
    if (homing && homing_moving_) {
      servo_.set_velocity_target(homing_.step(motor().position_rad(), dt));
      if (homing_.homes() != homes_applied_ && homing_.home_rad()) {
        // CiA 402: the zero is the home position plus the home offset (0x607C).
        const double inc_per_rad = config_.increments_per_revolution / (2.0 * std::numbers::pi);
        homes_applied_ = homing_.homes();
        origin_rad_ = *homing_.home_rad() + static_cast<double>(od_.get_int(dod::kHomeOffset, 0)) / inc_per_rad;
      }
      if (!homing_.active()) {
        homing_moving_ = false;
        servo_.hold();
      }
    }
    update_brake(dt);
    if (state_ == State::kQuickStopActive && master_lost_) {
      // A quick stop with nobody sending SYNC: the drive ramps down on its own clock, and once
      // stopped does what 0x605A says (1-4: disable, 5-8: stay in Quick Stop Active, holding).
      const double a = static_cast<double>(od_.get_int(dod::kQuickStopDeceleration, 0)) * 2.0 * std::numbers::pi /
                       config_.increments_per_revolution;
      quick_stop_velocity_ -= std::clamp(quick_stop_velocity_, -a * dt, a * dt);
      servo_.set_velocity_target(quick_stop_velocity_);
      const auto option = od_.get_int(dod::kQuickStopOptionCode, 0);
      if (quick_stop_velocity_ == 0.0 && std::abs(motor().velocity_rad_s()) < 1e-3 && option >= 1 && option <= 4) {
        state_ = State::kSwitchOnDisabled;
        was_enabled_ = false;
        power_off();
      }
    }
    servo_.step(dt);
    current_sum_ += motor().current_a();
    ++current_steps_;
  }
}

void VirtualDrive::advance_to(TimePoint now) {
  if (!physics_started_) {
    physics_at_ = now;
    physics_started_ = true;
    return;
  }
  const double dt = 1.0 / config_.servo_rate_hz;
  const double behind = std::chrono::duration<double>(now - physics_at_).count();
  if (!(behind >= dt)) return;
  // At most one second per call: a drive process that was stopped for longer does not replay it.
  const int steps = static_cast<int>(std::min(std::floor(behind / dt), config_.servo_rate_hz));
  servo_steps(steps, dt);
  physics_at_ = behind > 1.0 ? now
                             : physics_at_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                 std::chrono::duration<double>(steps * dt));
}

VirtualDrive::Consumer VirtualDrive::heartbeat_consumer() const noexcept {
  // 0x1016:1, read each time: a reset restores it without a write.
  const auto v = static_cast<std::uint32_t>(od_.get_int(canopen::od::kConsumerHeartbeatTime, 1));
  return {(v >> 16) & 0xFF, std::chrono::milliseconds{v & 0xFFFF}};
}

void VirtualDrive::supervise(TimePoint now) {
  const auto timeout = heartbeat_consumer().timeout;
  if (!master_armed_ || master_lost_ || timeout.count() == 0 || now - master_heard_ <= timeout) return;
  master_lost_ = true;
  emcy_.raise(0x8130, error_register::kCommunication, now);  // heartbeat error
  if (state_ != State::kOperationEnabled) return;
  switch (od_.get_int(dod::kAbortConnectionOptionCode, 0)) {
    case 1:
      raise_fault(0x8130, now);
      state_ = State::kFault;
      power_off();
      break;
    case 2:
      state_ = State::kSwitchOnDisabled;
      power_off();
      break;
    case 3:
      state_ = State::kQuickStopActive;
      quick_stop_velocity_ = motor().velocity_rad_s();  // the ramp starts where the motor is
      break;
    default: break;
  }
}

void VirtualDrive::poll(TimePoint now) {
  sdo_bus_.now = now;
  sdo_bus_.flush(now);
  if (sdo_bus_.silent) return;
  if (config_.real_time) advance_to(now);
  supervise(now);
  sdo_.poll(now);
  nmt_.poll(now);
  emcy_.poll(now);
  pdo_.poll(now, nmt_.state() == NmtState::kOperational);
}

std::string VirtualDrive::energy_report() const {
  const MotorEnergy& e = motor().energy();
  const nlohmann::json report = {{"node", config_.node},
                                 {"copper_j", e.copper_j},
                                 {"mechanical_j", e.mechanical_j},
                                 {"electrical_j", e.electrical_j},
                                 {"electrical_noregen_j", e.electrical_noregen_j},
                                 {"kinetic_j", motor().kinetic_j()},
                                 {"viscous_j", e.viscous_j},
                                 {"coulomb_j", e.coulomb_j},
                                 {"load_j", e.load_j},
                                 {"position_rad", motor().position_rad()}};
  return report.dump();
}

}  // namespace joule::vdrive
