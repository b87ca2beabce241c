// SPDX-License-Identifier: Apache-2.0
#pragma once
// Drive setup over SDO, before the cycle starts: check that the node is a CiA 402 drive that
// supports the streaming mode, read its rated current, then configure the PDOs the cycle uses
// (RPDO: controlword + target position or velocity; TPDO: statusword + position + velocity +
// current, or torque where the drive has no current object), the interpolation period, the mode
// and the heartbeat producer. Setup code: blocking, throws with the node and the step.

#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string_view>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/pdo.hpp"
#include "joule/canopen/sdo_client.hpp"
#include "joule/drives/cia402.hpp"

namespace joule::drives {

// How jouled moves the drive: it streams a position (CSP) or a velocity (CSV) every SYNC, or
// hands each move to the drive's own profile generator (PP: the target in 0x607A, the trapezoid
// in 0x6081/0x6083/0x6084, the new-set-point handshake of controlword bit 4).
enum class StreamMode { kCsp, kCsv, kPp };
Mode to_mode(StreamMode mode) noexcept;
constexpr std::string_view to_string(StreamMode mode) noexcept {
  return mode == StreamMode::kCsp ? "csp" : mode == StreamMode::kCsv ? "csv" : "pp";
}
// The RPDO carries a target position (CSP, PP) rather than a velocity (CSV).
constexpr bool targets_position(StreamMode mode) noexcept { return mode != StreamMode::kCsv; }

// What the first TPDO carries as the motor's current: 0x6078, the torque 0x6077 (over K), or
// nothing, for a drive that offers neither: it moves all the same, its energy is not measured.
enum class CurrentFeedback : std::uint8_t { kCurrent, kTorque, kNone };
std::string_view to_string(CurrentFeedback feedback) noexcept;

// Which PDOs carry the cycle's objects: jouled's own mapping (RPDO1: controlword + target; TPDO1:
// statusword + position (+ current or torque); TPDO2: velocity (+ the mean current)), or mappings
// the drive fixes (const in its EDS) that jouled picked because they carry exactly that.
struct PdoLayout {
  unsigned rpdo = 1;
  unsigned tpdo = 1;
  unsigned velocity_tpdo = 2;  // 0: none (the velocity is the position's change per period)
  bool fixed = false;          // the drive's own mappings: setup leaves them as they are
  // fixed: what the drive's TPDO carries after the position (nothing, current or torque).
  CurrentFeedback current = CurrentFeedback::kNone;
  // false (pp with a drive's fixed RPDO of the controlword alone): the target goes by SDO before
  // each move, and a stop is Halt (controlword bit 8).
  bool rpdo_target = true;
  friend bool operator==(const PdoLayout&, const PdoLayout&) = default;
};

// What a node must be (0x1000, 0x1018:1-4) for an axis to use it; an unset field is not checked.
struct ExpectedIdentity {
  std::optional<std::uint32_t> device_type, vendor_id, product_code, revision, serial;
};

// Homing (mode 6) parameters in the drive's units: 0x6098, 0x6099:1-2 (velocity units), 0x609A
// (increments/s²), 0x607C (increments; written when not 0).
struct HomingSetup {
  std::int8_t method = 37;
  std::uint32_t speed_search = 0, speed_zero = 0, acceleration = 0;
  std::int32_t offset = 0;
};

struct DriveSetupConfig {
  canopen::NodeId node = 1;
  StreamMode mode = StreamMode::kCsp;
  std::chrono::microseconds sync_period{10000};
  std::chrono::milliseconds heartbeat{100};  // producer time 0x1017; 0 disables
  PdoLayout layout{};                        // which RPDOs/TPDOs carry the cycle's objects
  // A vendor object holding the current's mean over the SYNC period (INTEGER32, mA), streamed
  // beside the velocity in the second TPDO; index 0: none.
  std::uint16_t current_mean_index = 0;
  std::uint8_t current_mean_sub = 0;
  // The master's heartbeat for the drive to consume (0x1016:1) and what losing it does
  // (0x6007: 0 nothing, 1 fault, 2 disable voltage, 3 quick stop). Node 0: not supervised.
  canopen::NodeId master_node = 0;
  std::chrono::milliseconds master_timeout{0};
  std::int16_t abort_connection_option = 3;
  ExpectedIdentity identity{};
  // The quick stop: 0x6085 in increments/s² at the motor (0: the drive's own) and 0x605A (-1: the
  // drive's own).
  std::uint32_t quick_stop_deceleration = 0;
  std::int16_t quick_stop_option = -1;
  // The drive's own following-error window 0x6065 in increments at the motor (0: the drive's
  // own): its check on its own encoder, the backstop behind jouled's.
  std::uint32_t following_error_window = 0;
  // jouled switches the brake through 0x60FE:01 bit 0: enabled in the mask 0x60FE:02 and set
  // (engaged) at setup.
  bool brake_output = false;
  // The rated current the config gives (mA; 0: none), used where the drive lacks 0x6075.
  std::uint32_t rated_current_ma = 0;
  // The drive must support homing mode (0x6502 bit 5), and gets these parameters.
  std::optional<HomingSetup> homing;
};

struct DriveInfo {
  std::uint32_t device_type = 0;       // 0x1000
  std::uint32_t supported_modes = 0;   // 0x6502
  std::uint32_t rated_current_ma = 0;  // 0x6075, or the config's where the drive lacks it
  bool has_rated_current = true;       // the drive has 0x6075
  bool has_current_actual = false;     // 0x6078 exists (else 0x6077 is streamed)
  bool has_torque_actual = false;      // 0x6077 exists (probed only without 0x6078)
  CurrentFeedback current_feedback = CurrentFeedback::kNone;
  bool supervised = false;              // 0x1016 and 0x6007 took the master's heartbeat
  bool quick_stop = true;               // 0x605A and 0x6085 exist (else a fault disables the voltage)
  bool following_error_window = false;  // 0x6065 took the configured window
  std::string supervision_problem;      // why not, for the log
};

class DriveSetupError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The modes a 0x6502 value offers, by name ("profile position (pp), homing (hm)"; "none").
std::string mode_list(std::uint32_t supported_modes);

// 0x60C2: the period as value × 10^index s, value 1..255, index -6..0, in milliseconds where it
// can be. Throws for a period that has no such form (e.g. 0 or 300.5 ms).
std::pair<std::uint8_t, std::int8_t> interpolation_period(std::chrono::microseconds period);

canopen::PdoConfig cycle_rpdo(const DriveSetupConfig& config);
canopen::PdoConfig cycle_tpdo(const DriveSetupConfig& config, CurrentFeedback feedback);
// The second TPDO: velocity actual value (the first has no room for it), and the mean current
// where the config names its object.
canopen::PdoConfig cycle_velocity_tpdo(const DriveSetupConfig& config);

// Every SDO write of the setup in order, after the checks.
std::vector<canopen::SdoWrite> setup_writes(const DriveSetupConfig& config, CurrentFeedback feedback);

DriveInfo setup_drive(canopen::Bus& bus, const DriveSetupConfig& config, const canopen::SdoConfig& sdo = {});

}  // namespace joule::drives
