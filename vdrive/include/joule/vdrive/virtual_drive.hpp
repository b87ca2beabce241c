// SPDX-License-Identifier: Apache-2.0
#pragma once
// joule-vdrive's drive: a CiA 402 servo on a CAN bus that any standard CANopen master can use.
// It is a full CiA 301 slave (NMT, heartbeat, node guarding, SDO server, dynamic PDOs, EMCY with
// error history) over a dictionary with the objects a CSP/CSV drive has, runs the drive state
// machine, and moves an exact motor model through its own servo cascade, stepped a SYNC period
// per SYNC so that every run is deterministic. It knows the true energy of what it did.
//
// Manufacturer objects:
//   0x2000 true energy since power-on or reset, REAL64 J, read-only: 1 copper, 2 mechanical,
//          3 electrical with regeneration, 4 electrical without, 5 kinetic now, 6 viscous,
//          7 Coulomb, 8 load.  0x2001 (UNSIGNED8, wo): writing 1 resets them.
//   0x2002 SYNCs received since power-on (UNSIGNED32, ro): a test tells from it whether a SYNC
//          still reaches the drive, which a candump under load cannot.
//   0x2003 the truth of the last move alone, latched at its boundaries: subs 1-8 as 0x2000 (5:
//          the change of kinetic energy), 9 its length in s (REAL64), 10 moves so far (u32). A
//          move begins at the SYNC whose target (0x607A or 0x60FF) differs from the last one and
//          ends at the first SYNC of a rest of 50 ms (three SYNCs at least: the target unchanged,
//          the motor below a hundredth of the move's top speed), so a load's holding current
//          before and after is not in it. A window of less than ten increments' travel is a servo
//          holding, not a move, and leaves the last move's truth as it was.
//   0x2100 fault injection: 1 heartbeat on (u8 rw), 2 silent (u8 rw), 3 raise a fault with this
//          EMCY code (u16 wo), 4 ignore RPDOs for N SYNC cycles (u32 wo), 5 delay SDO answers by
//          N ms (u16 rw).
//   0x2010 the current's mean over the last SYNC period (INTEGER32 mA, PDO-mappable), as drives
//          with an averaged current object offer it; jouled may stream it (an axis's
//          `current_mean`). The other objects here are the emulator's own.
//   0x2200 one read-write object of every type: 1 u8 .. 4 u64, 5 i8 .. 8 i64, 9 f32, 10 f64,
//          11 string, 12 domain (up to 64 KiB), for tools and their tests.

#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "joule/canopen/bus.hpp"
#include "joule/canopen/slave/dictionary.hpp"
#include "joule/canopen/slave/emcy_producer.hpp"
#include "joule/canopen/slave/nmt_slave.hpp"
#include "joule/canopen/slave/pdo_slave.hpp"
#include "joule/canopen/slave/sdo_server.hpp"
#include "joule/drives/cia402.hpp"
#include "joule/vdrive/dc_link.hpp"
#include "joule/vdrive/homing.hpp"
#include "joule/vdrive/profile_modes.hpp"
#include "joule/vdrive/servo_loop.hpp"

namespace joule::vdrive {

inline constexpr std::uint16_t kCurrentMeanObject = 0x2010;

// A holding brake on the motor (a spring-applied friction brake: engaged without power). The
// drive releases it while its power stage holds the motor in Operation Enabled or Quick Stop
// Active and the master does not set it (0x60FE:01 bit 0 "set brake", enabled by 0x60FE:02);
// it closes and opens in its mechanical times. A drive that manages the brake keeps the motor
// under control for power_off_delay after leaving those states, so the brake is closed before the
// load hangs on it; 0 is a drive that switches its power stage off at once.
struct BrakeConfig {
  double torque_nm = 0.0;  // holding torque; 0: no brake
  std::chrono::milliseconds engage{30};
  std::chrono::milliseconds release{50};
  std::chrono::milliseconds power_off_delay{0};
};

struct VirtualDriveConfig {
  canopen::NodeId node = 2;
  std::string name = "joule-vdrive";
  std::uint32_t serial = 1;
  // The producer heartbeat time 0x1017 at power-on and after a reset node (ms, 0: off, the
  // standard's default): what a drive configured and stored (0x1010) comes up with.
  std::uint16_t heartbeat_ms = 0;
  vdrive::MotorParameters motor{};
  vdrive::ServoTuning tuning{};
  double increments_per_revolution = 4096.0;  // encoder resolution (0x608F)
  double rated_current_a = 3.0;               // 0x6075
  double rated_torque_nm = 0.33;              // 0x6076
  // The servo (current and velocity loops) runs at a fixed rate, as a real drive's does, whatever
  // the SYNC period: 0x6078 reports the current of the last servo step before the SYNC.
  double servo_rate_hz = 16000.0;
  // true: the physics runs on the drive's own clock (poll() and each frame advance it to `now`),
  // as a real drive's does, so a drive nobody sends SYNC to keeps doing what it was told. false:
  // each SYNC steps it by one interpolation period (deterministic, for unit tests).
  bool real_time = false;
  double following_error_window_rad = 0.1;                // 0x6065 default, converted to increments
  std::chrono::milliseconds following_error_timeout{10};  // 0x6066
  BrakeConfig brake{};
  // A drive that offers less (a widely used open-source mock drive does): objects it lacks, and
  // a statusword that reads 0 until the first controlword arrives.
  std::vector<std::uint16_t> hidden_objects;
  bool statusword_after_controlword = false;
  // A drive as its vendor's EDS (CiA 306) describes it: the objects it lacks taken out (the truth
  // and the test controls, 0x2000-0x2003 and 0x2100, stay), its identity, modes (0x6502) and PDO
  // communication and mapping parameters with their defaults and access (a `const` mapping is
  // fixed), the access of every object both have, and integer objects only it has (0x60E3).
  std::string eds;
  // The machine's limit and home switches and the encoder's index pulse (homing mode 6), at motor
  // positions where the motor is at 0 at power-on; the encoder is incremental: 0x6064 counts from
  // there until a homing sets the origin.
  HomingSwitches switches{};
  // The DC link this drive shares with others (dc_link.hpp), or a supply of its own.
  std::shared_ptr<DcLink> dc_link;
};

class VirtualDrive {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;

  VirtualDrive(canopen::Bus& bus, const VirtualDriveConfig& config);

  void boot(TimePoint now);
  // Every received frame; SYNC steps the drive by one interpolation period.
  void on_frame(const canopen::Frame& frame, TimePoint now);
  // Heartbeats, event TPDOs, delayed SDO answers, timeouts.
  void poll(TimePoint now);
  // The process hosting the drive was not scheduled from `since` to `now` (a real drive's
  // controller never stops): it could hear nothing meanwhile, so its heartbeat consumer counts
  // from `now` rather than blaming a master it could not hear. Called before poll().
  void resumed_after_stall(TimePoint since, TimePoint now) noexcept;

  drives::State state() const noexcept { return state_; }
  const vdrive::MotorModel& motor() const noexcept { return servo_.motor(); }
  // 0x2003: the last move's truth (while one runs, the move so far).
  struct MoveTruth {
    MotorEnergy energy{};
    double kinetic_change_j = 0.0;
    double duration_s = 0.0;
    std::uint32_t moves = 0;
    bool running = false;
  };
  MoveTruth move_truth() const noexcept;
  const vdrive::ServoLoop& servo() const noexcept { return servo_; }
  canopen::slave::Dictionary& dictionary() noexcept { return od_; }
  canopen::NodeId node() const noexcept { return config_.node; }
  // "energy of node 2: copper 0.123 J, ..." for the energy file.
  std::string energy_report() const;

 private:
  void build_dictionary();
  void take_from_eds(const std::string& path);
  void add_identity();
  void add_device_control();
  void add_feedback();
  void add_motion();
  void add_homing();
  void add_truth();
  void track_move_truth(double period_s) noexcept;
  void add_type_tests();
  void add_fault_injection();
  void step_sync(TimePoint now);
  void advance_state(TimePoint now);
  void check_following_error(drives::Mode mode, TimePoint now);
  // Real time: the servo from the last step to `now`, in servo steps (bounded per call).
  void advance_to(TimePoint now);
  // `steps` servo steps of `dt` that end at `end` (the DC link's grid).
  void servo_steps(int steps, double dt, TimePoint end);
  std::size_t link_member_ = 0;
  // The heartbeat consumer (0x1016) and the abort connection option (0x6007).
  void supervise(TimePoint now);
  struct Consumer {
    unsigned node;  // whose heartbeat (0: none)
    std::chrono::milliseconds timeout;
  };
  Consumer heartbeat_consumer() const noexcept;
  void raise_fault(std::uint16_t code, TimePoint now);
  double period_s() const noexcept;
  double interpolation_period_s(TimePoint now) noexcept;

  // SDO answers can be delayed (fault injection): the drive's server speaks through this bus.
  class DelayBus final : public canopen::Bus {
   public:
    DelayBus(canopen::Bus& inner) : inner_(inner) {}
    std::error_code send(const canopen::Frame& frame) noexcept override;
    bool receive(canopen::ReceivedFrame& out, std::error_code& ec) noexcept override { return inner_.receive(out, ec); }
    bool wait(std::chrono::nanoseconds t, std::error_code& ec) noexcept override { return inner_.wait(t, ec); }
    std::error_code set_filters(std::span<const canopen::Filter> f) noexcept override { return inner_.set_filters(f); }
    std::error_code set_error_frames(bool e) noexcept override { return inner_.set_error_frames(e); }
    const canopen::BusStats& stats() const noexcept override { return inner_.stats(); }
    std::string_view name() const noexcept override { return inner_.name(); }
    int native_handle() const noexcept override { return inner_.native_handle(); }
    void flush(TimePoint now);
    std::chrono::milliseconds delay{0};
    TimePoint now{};
    bool silent = false;

   private:
    canopen::Bus& inner_;
    std::deque<std::pair<TimePoint, canopen::Frame>> queue_;
  };

  VirtualDriveConfig config_;
  canopen::Bus& bus_;
  DelayBus sdo_bus_;
  canopen::slave::Dictionary od_;
  canopen::slave::SdoServer sdo_;
  canopen::slave::NmtSlave nmt_;
  canopen::slave::PdoSlave pdo_;
  canopen::slave::EmcyProducer emcy_;
  vdrive::ServoLoop servo_;
  drives::State state_ = drives::State::kNotReadyToSwitchOn;
  std::uint16_t last_controlword_ = 0;
  bool fault_ = false;
  std::uint16_t fault_code_ = 0;
  double following_error_since_s_ = -1.0;
  double time_s_ = 0.0;
  std::uint64_t syncs_received_ = 0;  // 0x2002
  struct MoveWindow {                 // 0x2003
    bool active = false;
    std::int64_t position_target = 0, velocity_target = 0;
    MotorEnergy start{}, at_rest{};
    double kinetic_start_j = 0.0, kinetic_at_rest_j = 0.0;
    double elapsed_s = 0.0, elapsed_at_rest_s = 0.0, peak_speed_rad_s = 0.0;
    double position_start_rad = 0.0, position_at_rest_rad = 0.0;
    bool travelled = false;  // ten increments or more from where it began: a move
    int rest_syncs = 0;
    MoveTruth latched{};
  } window_{};
  TimePoint last_sync_at_{};  // real time: the SYNC interval as measured
  std::array<double, 3> sync_intervals_s_{};
  std::size_t sync_interval_count_ = 0;
  double mean_current_a_ = 0.0;  // over the servo steps of the last SYNC period (0x2010)
  double current_sum_ = 0.0;     // real time: the servo steps since the last SYNC
  int current_steps_ = 0;
  TimePoint physics_at_{};  // real time: where the physics is
  bool physics_started_ = false;
  // The master's heartbeat as 0x1016:1 consumes it: armed by its first heartbeat (CiA 301).
  TimePoint master_heard_{};
  bool master_armed_ = false;
  bool master_lost_ = false;
  double quick_stop_velocity_ = 0.0;  // the quick stop's demand when no SYNC drives it
  // The brake (config_.brake): the servo clock, the command's last change, the power-off instant.
  void power_off();
  void update_brake(double dt);
  double brake_clock_s_ = 0.0;
  bool brake_release_command_ = false;
  double brake_switched_at_s_ = -1e9;
  double power_off_at_s_ = -1.0;
  bool controlword_seen_ = false;
  bool was_enabled_ = false;
  bool prev_bit7_ = false;
  ProfilePosition pp_;
  std::uint64_t setpoint_sync_ = 0;  // 0x2004: the SYNC at which pp took its last set-point
  ProfileVelocity pv_;
  // Homing (mode 6): the drive's own moves, and the origin 0x6064 counts from (motor rad).
  void step_homing(std::uint16_t controlword);
  double reported_position_rad() const noexcept { return motor().position_rad() - origin_rad_; }
  Homing homing_;
  double origin_rad_ = 0.0;
  std::uint32_t homes_applied_ = 0;
  bool homing_moving_ = false;  // the servo follows the homing's velocity demand
  bool prev_home_bit4_ = false;
  drives::Mode active_mode_{};  // the mode the last SYNC ran in Operation Enabled (none: 0)
};

}  // namespace joule::vdrive
