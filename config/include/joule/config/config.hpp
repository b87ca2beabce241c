// SPDX-License-Identifier: Apache-2.0
#pragma once
// jouled's configuration: the YAML file, read into plain structs and checked before anything
// touches the bus. Unknown keys are errors (typos must not pass silently); every error names
// file:line:column, the key, and what was expected. The reference is in the README.

#include <chrono>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "joule/config/error.hpp"
#include "joule/drives/setup.hpp"
#include "joule/profiles/energy.hpp"
#include "joule/profiles/kind.hpp"
#include "joule/profiles/plan.hpp"

namespace joule::config {

inline constexpr std::size_t kMaxAxes = 16;  // the real-time cycle's fixed capacity

// One CAN bus: its own interface, bit rate, SYNC and master heartbeat. jouled keeps every bus's
// cycle in one real-time thread; each axis names its bus.
struct BusConfig {
  std::string name = "can0";  // what axes and commands call it (the single `bus:` is named after its interface)
  std::string interface = "can0";
  unsigned bitrate = 500000;
  std::chrono::microseconds sync_period{10000};
  std::chrono::milliseconds boot_timeout{5000};
  std::chrono::milliseconds sdo_timeout{500};
  // jouled's own heartbeat, which every drive consumes (0x1016) to stop itself when jouled dies.
  unsigned master_node_id = 127;
  std::chrono::milliseconds master_heartbeat{100};  // 0: none (the drives are not supervised)
  // Who produces the SYNC: the kernel (a CAN_BCM cyclic job, regular whatever user space does),
  // jouled's cycle, or the kernel where the kernel has CAN_BCM (auto).
  enum class SyncSource : std::uint8_t { kAuto, kKernel, kUser };
  SyncSource sync = SyncSource::kAuto;
  unsigned sync_counter = 0;  // the SYNC counter's overflow value 2..240 (0x1019); 0: no counter
  double load = 0.0;          // fraction of the bitrate the cycle needs (cycle_bus_load)
  // A simulated bus (interface: sim): in-process virtual drives instead of CAN.
  bool simulated() const noexcept { return interface == "sim"; }
};
inline constexpr std::size_t kMaxBuses = 8;

// What a drive does when it loses jouled's heartbeat (0x6007, CiA 402).
enum class MasterLost : std::int16_t { kNone = 0, kFault = 1, kDisable = 2, kQuickStop = 3 };

struct AxisLimits {
  double position_min_rad = -1e300, position_max_rad = 1e300;
  profiles::Limits motion{};  // velocity, acceleration, jerk (axis side)
  double current_a = 1e300;
  double following_error_rad = 0.5;  // reference minus actual; above it the axis stops
  double max_duration_s = 300.0;     // no move (nor an auto duration, nor a deadline) is longer
};

struct MotorConfig {
  profiles::Motor model{};       // inertia, resistance, torque constant, friction, gear, standby
  double rated_current_a = 0.0;  // 0: read 0x6075 from the drive
};

// A holding brake (a vertical axis): the drive switches it (it engages the brake itself when it
// leaves Operation Enabled, holding the motor meanwhile), or jouled does through 0x60FE:01 bit 0
// "set brake". Either way jouled moves the axis only release_delay after Operation Enabled, and a
// disable or a stop of jouled first brings the axis to rest, engages the brake and waits
// engage_delay with the motor held before the drive is disabled.
struct BrakeConfig {
  enum class Control : std::uint8_t { kNone, kDrive, kJouled };
  Control control = Control::kNone;
  std::chrono::milliseconds engage_delay{100};
  std::chrono::milliseconds release_delay{100};
};

// The drive's own quick stop (CiA 402): its deceleration 0x6085 and what it does once stopped
// (0x605A: 1-4 disable afterwards, 5-8 stay in Quick Stop Active holding the axis, as a vertical
// axis needs). Unset: the drive's own values.
struct QuickStopConfig {
  std::optional<double> deceleration_rad_s2;  // axis side
  std::optional<int> option_code;
};

// Homing (CiA 402 homing mode 6): the drive finds its home with one of its methods (0x6098) at
// these speeds (0x6099:1-2) and acceleration (0x609A), all at the axis; the zero lies `offset`
// from the home (0x607C: zero = home + offset, so the home reads -offset). An axis with homing
// and an incremental encoder refuses moves until it is homed (and again after a reboot);
// `on_start` homes it once jouled has enabled it.
struct HomingConfig {
  int method = 37;
  double speed_search_rad_s = 0.0;  // 0x6099:1, towards the switch
  double speed_zero_rad_s = 0.0;    // 0x6099:2, towards the zero (index, edge)
  double acceleration_rad_s2 = 0.0;
  double offset_rad = 0.0;
  std::chrono::milliseconds timeout{30000};  // jouled gives up and stops it
  bool on_start = false;
};
// Velocity commands (`velocity`, joulectl jog): a watchdog and how briskly a change is made.
struct VelocityCommandConfig {
  std::chrono::milliseconds timeout{500};  // no new command for this long: the axis ramps to rest
  double acceleration_rad_s2 = 0.0;        // a change's pace (0: half the acceleration limit)
};
// Whether the method moves the axis (35 and 37 take the present position).
constexpr bool homing_moves(int method) noexcept { return method != 35 && method != 37; }

inline constexpr std::chrono::milliseconds kSimulatedFeedbackTimeout{500};

inline constexpr std::size_t kNoDcBus = static_cast<std::size_t>(-1);
inline constexpr std::size_t kMaxDcBuses = 8;

// dc_buses: drives that share one supply (a battery and its DC link). The supply pays for the
// axes' summed power: motoring at motoring_efficiency; braking power feeds the other axes first,
// and what is left goes back at regen_efficiency, or into the brake resistor (nothing back).
struct DcBusConfig {
  std::string name;
  bool brake_resistor = false;
  // A multi-axis move on this supply may start each axis at its own time within the move's
  // duration, where that lowers the supply's energy (the battery objective): off by default,
  // since it changes the path (a base's wheels must move together).
  bool stagger = false;
  double regen_efficiency = 1.0, motoring_efficiency = 1.0;  // its axes' (they must agree)
  std::vector<std::size_t> axes;                             // indices into Config::axes, in order
};

struct AxisConfig {
  std::string name;
  std::size_t bus = 0;            // index into Config::buses
  std::size_t dc_bus = kNoDcBus;  // index into Config::dc_buses, or on a supply of its own
  unsigned node = 0;
  drives::StreamMode mode = drives::StreamMode::kCsp;
  std::string eds;  // optional: the mapping is checked against it
  double encoder_increments = 4096;
  double gear_ratio = 1.0;
  MotorConfig motor{};
  AxisLimits limits{};
  std::chrono::milliseconds heartbeat_timeout{300};
  // No trusted TPDO for this long while jouled drives the drive: "feedback lost", a quick stop.
  // 0: ten SYNC periods (on the simulated bus, kSimulatedFeedbackTimeout).
  std::chrono::milliseconds feedback_timeout{0};
  double position_tolerance_rad = 2e-3;           // a move is complete within this of its target
  std::chrono::milliseconds settle_timeout{500};  // after T, how long the axis may take to get there
  VelocityCommandConfig velocity_commands{};
  profiles::Kind profile = profiles::Kind::kOptimal;
  profiles::TimingMode timing = profiles::TimingMode::kOptimal;
  // How the drive's feedback describes its current, for the energy it reports.
  std::uint16_t current_mean_index = 0;  // a vendor object: the current's mean over the SYNC period (INTEGER32 mA)
  std::uint8_t current_mean_sub = 0;
  double current_delay_s = 0.0;  // how long before the SYNC the drive samples 0x6078
  MasterLost on_master_lost = MasterLost::kQuickStop;
  bool absolute_encoder = false;        // encoder_type: absolute (the position survives a reboot)
  drives::ExpectedIdentity identity{};  // 0x1000 and 0x1018 the node must show
  BrakeConfig brake{};
  QuickStopConfig quick_stop{};
  std::optional<HomingConfig> homing;
  // Moves wait for a homing: the axis homes and its encoder forgets its position at power-off.
  bool needs_homing() const noexcept { return homing.has_value() && !absolute_encoder; }
  // With an EDS: what the drive offers for each of jouled's features, one line each (for
  // `jouled --check`), and the current feedback the cycle will map.
  std::vector<std::string> eds_features;
  // The PDOs the cycle uses: jouled's own mappings, or the drive's fixed ones its EDS describes.
  drives::PdoLayout pdo_layout{};
  // mode pp: how many profile jerks (0x60A4:01..n) an S-curve move writes, the same jerk to each,
  // with 0x6086 = 3; 0: the drive runs trapezoids only (its EDS has no writable 0x6086/0x60A4).
  // Without an EDS, 1: CiA 402's profile jerk 1.
  std::uint8_t profile_jerk_subs = 1;
};

struct ControlConfig {
  std::string socket = "/run/joule/jouled.sock";
  unsigned mode = 0660;
  std::string group = "joule";
};

struct LogConfig {
  std::string directory = "/var/log/joule";
  bool trace_csv = false;
  bool trace_candump = false;
};

// Prometheus text-format metrics for node-exporter's textfile collector, rewritten atomically
// (a temporary file renamed over it) every period. Empty textfile: none.
struct MetricsConfig {
  std::string textfile;
  std::chrono::milliseconds period{10000};
};

struct RealtimeConfig {
  int priority = 80;  // SCHED_FIFO priority, 1..99
  int cpu = -1;       // -1: any
};

struct Config {
  std::vector<BusConfig> buses{BusConfig{}};  // `bus:` (one) or `buses:` (a list), never empty
  std::vector<AxisConfig> axes;
  std::vector<DcBusConfig> dc_buses;
  // A fault on one bus (a drive fault, a lost node, bus-off) stops that bus's axes; with this
  // set, every other bus's moving axes ramp down as well (one machine), else they move on.
  bool stop_all_on_fault = true;
  ControlConfig control;
  LogConfig log;
  RealtimeConfig realtime;
  MetricsConfig metrics;
  std::vector<std::string> warnings;  // e.g. a bus load above 70 %

  const BusConfig& bus_of(const AxisConfig& axis) const { return buses.at(axis.bus); }
  // The axes on bus `bus`, as indices into axes, in order.
  std::vector<std::size_t> axes_on(std::size_t bus) const;
};

// mode pp: the kinds a drive's own generator runs on its jerk-limited ramp (0x6086 = 3, profile
// jerk 0x60A4): the s-curve and the quadratic spline, its S-curve without a constant
// acceleration. The trapezoid runs on its linear ramp; no other kind runs in pp.
bool runs_on_profile_jerk(profiles::Kind kind) noexcept;

// Parses and checks; throws ConfigError. `source` names the file in messages; relative EDS paths
// are taken from `base_dir` (load() uses the file's own directory).
Config parse(const std::string& yaml, const std::string& source = "config", const std::string& base_dir = "");
Config load(const std::string& path);

// Bits on the wire for a classic frame of `dlc` bytes with an 11-bit id, worst-case stuffing.
unsigned frame_bits(unsigned dlc) noexcept;
// The cycle's load of bus `bus`: per SYNC the SYNC frame and, per axis on it, its RPDO (6 bytes)
// and two TPDOs (8 and 4 bytes), as drive setup configures them.
double cycle_bus_load(const Config& config, std::size_t bus = 0) noexcept;
// How many axes like the bus's (the heaviest of them) fit in its SYNC period at its bitrate, by
// the arithmetic of cycle_bus_load.
std::size_t max_axes(const Config& config, std::size_t bus = 0) noexcept;
// With a kernel SYNC, how long after each SYNC the bus's cycle runs: once every TPDO of that SYNC
// has had its time on the wire, plus a margin (a tenth of the period, 100 µs at least).
std::chrono::nanoseconds cycle_phase(const Config& config, std::size_t bus = 0) noexcept;

}  // namespace joule::config
