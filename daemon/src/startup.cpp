#include "joule/daemon/daemon.hpp"

// jouled's start-up: the logs and the control socket, the buses, another master, the boot-up of
// every node, the drives' setup over SDO, the cycle and its SYNC, enabling.

#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <set>
#include <stdexcept>

#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/canopen/little_endian.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/drives/setup.hpp"

namespace joule::daemon {
namespace {

constexpr auto kEnableWait = std::chrono::seconds{10};

}  // namespace

Daemon::Daemon(config::Config config) : config_(std::move(config)) {
  journal_ = Journal::stderr_is_journal();
  brakes_.resize(config_.axes.size());
  for (const auto& a : config_.axes) axis_names_.push_back(a.name);
}

Daemon::~Daemon() {
  if (rt_) rt_->stop();
  if (signal_fd_ >= 0) ::close(signal_fd_);
}

int Daemon::run() {
  for (const auto& w : config_.warnings) log(4, w);
  // Signals are taken through a signalfd in the worker loop; the RT thread inherits the mask.
  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &mask, nullptr);
  signal_fd_ = ::signalfd(-1, &mask, SFD_NONBLOCK | SFD_CLOEXEC);
  ::signal(SIGPIPE, SIG_IGN);

  // Everything that can fail without the bus is checked before it is touched.
  open_logs();
  control_ = std::make_unique<ControlServer>(config_.control.socket, config_.control.mode, config_.control.group);
  open_buses();
  notify_.status("listening for another master");
  listen_for_other_masters();
  notify_.status("waiting for boot-up");
  wait_for_boot();
  units_.resize(config_.axes.size());
  current_feedback_.resize(config_.axes.size(), drives::CurrentFeedback::kCurrent);
  for (std::size_t i = 0; i < config_.axes.size(); ++i) configure(i);
  start_cycle();
  enable_all();
  AxisMask home_now = 0;  // homing: on_start, once every axis is enabled (the loop runs it)
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (config_.axes[i].homing && config_.axes[i].homing->on_start) home_now |= AxisMask{1} << i;
  }
  if (home_now != 0) start_homing(home_now, std::nullopt, nullptr);
  char ready[200];
  std::snprintf(ready, sizeof ready, "%zu axes enabled, SYNC every %.3g ms on %s from %s", config_.axes.size(),
                std::chrono::duration<double, std::milli>(config_.bus.sync_period).count(),
                config_.bus.interface.c_str(), kernel_sync_ ? "the kernel (CAN_BCM)" : "user space");
  log(6, std::string("ready: ") + ready + ", control socket " + config_.control.socket, with_id(message_id::kReady));
  notify_.ready(ready);
  loop();
  return 0;
}

void Daemon::open_logs() {
  make_directories(config_.log.directory);
  moves_ = MoveLog(config_.log.directory + "/moves.jsonl");
  moves_.open();
  metrics_ = std::make_unique<Metrics>(axis_names_, config_.bus.interface);
  if (!config_.metrics.textfile.empty()) {
    const std::string dir = std::filesystem::path(config_.metrics.textfile).parent_path().string();
    if (::access(dir.c_str(), W_OK) != 0) {
      throw std::runtime_error("metrics.textfile " + config_.metrics.textfile + ": cannot write into " + dir + ": " +
                               std::strerror(errno) +
                               " (create the directory and let jouled's user write there, e.g. node-exporter's "
                               "textfile directory with group joule)");
    }
  }
  if (config_.log.trace_csv) {
    trace_csv_ = LogFile(config_.log.directory + "/trace.csv", trace_csv_header());
    trace_csv_.open();
  }
  if (config_.log.trace_candump) {
    trace_candump_ = LogFile(config_.log.directory + "/bus.log");
    trace_candump_.open();
  }
}

void Daemon::open_buses() {
  notify_.status("opening " + config_.bus.interface);
  if (config_.bus.simulated()) {
    notify_.status("starting the simulated drives");
    simulation_ = std::make_unique<Simulation>(config_);
    log(5, "bus.interface is sim: " + simulation_->describe());
  }
  worker_bus_ = open_bus(false);
  rt_bus_ = open_bus(true);
  if (config_.log.trace_candump) trace_bus_ = open_bus(false);
  // The cycle's socket sees what the cycle uses: NMT, SYNC and EMCY, the four TPDOs, heartbeats
  // (and error frames), never the SDO traffic of the worker and of commissioning tools.
  namespace cob = canopen::cob;
  const std::array<canopen::Filter, 7> rt_filters{
      canopen::Filter::standard(cob::kNmt, 0x7FF),
      canopen::Filter::standard(cob::kSync, cob::kFunctionCodeMask),
      canopen::Filter::standard(cob::kTpdo1Base, cob::kFunctionCodeMask),
      canopen::Filter::standard(cob::tpdo(2, 0), cob::kFunctionCodeMask),
      canopen::Filter::standard(cob::tpdo(3, 0), cob::kFunctionCodeMask),
      canopen::Filter::standard(cob::tpdo(4, 0), cob::kFunctionCodeMask),
      canopen::Filter::standard(cob::kHeartbeatBase, cob::kFunctionCodeMask)};
  if (auto ec = rt_bus_->set_filters(rt_filters)) throw std::runtime_error("cannot set CAN filters: " + ec.message());
}

void Daemon::listen_for_other_masters() {
  const auto listen = std::max<std::chrono::milliseconds>(
      std::chrono::milliseconds{300},
      std::chrono::duration_cast<std::chrono::milliseconds>(3 * config_.bus.sync_period));
  const auto deadline = Clock::now() + listen;
  const unsigned own_heartbeat = canopen::cob::heartbeat(static_cast<canopen::NodeId>(config_.bus.master_node_id));
  while (Clock::now() < deadline) {
    std::error_code ec;
    if (!worker_bus_->wait(std::chrono::milliseconds{10}, ec)) continue;
    canopen::ReceivedFrame r;
    for (int i = 0; i < 10000 && worker_bus_->receive(r, ec); ++i) {
      const canopen::Frame& f = r.frame;
      if (f.kind() != canopen::FrameKind::kData || f.extended()) continue;
      const std::uint32_t id = f.id();
      const char* what = id == canopen::cob::kSync     ? "a SYNC"
                         : id == canopen::cob::kNmt    ? "an NMT command"
                         : canopen::cob::is_sdo_rx(id) ? "an SDO request"
                         : id == own_heartbeat         ? "a heartbeat from bus.master_node_id"
                                                       : nullptr;
      if (what == nullptr) continue;
      throw std::runtime_error("another master is on " + config_.bus.interface + ": it sent " + what + " (COB-ID " +
                               canopen::cob_id_hex(id) +
                               ") while jouled listened before sending anything; stop it (another jouled? systemctl "
                               "status jouled), or give this jouled its own bus");
    }
  }
}

void Daemon::wait_for_boot() {
  std::set<unsigned> missing;
  for (const auto& a : config_.axes) missing.insert(a.node);
  for (int attempt = 0; attempt < 2 && !missing.empty(); ++attempt) {
    // The master resets the nodes it owns, so each starts from its power-on state.
    for (unsigned n : missing) {
      if (auto ec =
              worker_bus_->send(canopen::nmt_frame(canopen::NmtCommand::kResetNode, static_cast<canopen::NodeId>(n)))) {
        throw std::runtime_error("cannot send on " + config_.bus.interface + ": " + ec.message());
      }
    }
    const auto deadline = Clock::now() + config_.bus.boot_timeout;
    while (!missing.empty() && Clock::now() < deadline) {
      std::error_code ec;
      if (!worker_bus_->wait(std::chrono::milliseconds{20}, ec)) continue;
      canopen::ReceivedFrame r;
      for (int i = 0; i < 10000 && worker_bus_->receive(r, ec); ++i) {
        const auto heard = canopen::parse_error_control(r.frame);
        if (heard && heard->state == canopen::NmtState::kBootUp) missing.erase(heard->node);
      }
    }
    if (!missing.empty() && attempt == 0)
      log(4, "no boot-up yet from " + std::to_string(missing.size()) + " node(s); resetting them again");
  }
  if (!missing.empty()) {
    std::string nodes;
    for (unsigned n : missing) nodes += (nodes.empty() ? "" : ", ") + std::to_string(n);
    throw std::runtime_error(
        "no boot-up from node " + nodes + " on " + config_.bus.interface + " within " +
        std::to_string(config_.bus.boot_timeout.count()) +
        " ms after two NMT resets: check power, wiring, termination, node ids and bus.bitrate (candump " +
        config_.bus.interface + " shows what is there)");
  }
}

std::unique_ptr<canopen::Bus> Daemon::open_bus(bool realtime) const {
  if (simulation_) return simulation_->connect(realtime ? "jouled-rt" : "jouled");
  canopen::SocketCanOptions options;
  // The cycle never waits: a full transmit queue fails its send at once (counted), no retry pause.
  if (realtime) options.tx_retry.max_retries = 0;
  return std::make_unique<canopen::SocketCanBus>(config_.bus.interface, options);
}

AxisSetup axis_setup(const config::AxisConfig& a, const drives::DriveUnits& units,
                     drives::CurrentFeedback current_feedback) {
  AxisSetup s;
  s.node = static_cast<canopen::NodeId>(a.node);
  s.mode = a.mode;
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
  s.heartbeat_timeout = a.heartbeat_timeout;
  return s;
}

void Daemon::start_cycle() {
  CycleSetup setup;
  setup.period = config_.bus.sync_period;
  setup.master_node = static_cast<canopen::NodeId>(config_.bus.master_node_id);
  setup.master_heartbeat = config_.bus.master_heartbeat;
  for (std::size_t i = 0; i < config_.axes.size(); ++i)
    setup.axes.push_back(axis_setup(config_.axes[i], units_[i], current_feedback_[i]));
  // What the cycle's socket queued during set-up (jouled's own resets, the boot-ups) is old news.
  {
    canopen::ReceivedFrame old;
    std::error_code ec;
    for (int i = 0; i < 100000 && rt_bus_->receive(old, ec); ++i) {}
  }
  // The SYNC from the kernel's timer where it can (CAN_BCM), else from the cycle.
  if (config_.bus.sync != config::BusConfig::SyncSource::kUser && !config_.bus.simulated()) {
    try {
      kernel_sync_ = std::make_unique<canopen::KernelSync>(config_.bus.interface);
    } catch (const std::system_error& e) {
      if (config_.bus.sync == config::BusConfig::SyncSource::kKernel) {
        throw std::runtime_error(std::string("bus.sync is kernel but ") + e.what());
      }
      log(4, std::string("SYNC from user space: ") + e.what() + "; a late cycle then delays its SYNC");
    }
  }
  setup.kernel_sync = kernel_sync_ != nullptr;
  setup.sync_counter = static_cast<std::uint8_t>(config_.bus.sync_counter);
  cycle_ = std::make_unique<Cycle>(*rt_bus_, setup, config_.log.trace_csv);
  cycle_->assume_booted(Clock::now());  // a node silent from now on is lost after its timeout
  for (const auto& a : config_.axes) send_nmt(canopen::NmtCommand::kStart, a.node);

  // Only SDO answers reach the worker's socket from now on.
  const std::array<canopen::Filter, 1> sdo_filter{
      canopen::Filter::standard(canopen::cob::kSdoTxBase, canopen::cob::kFunctionCodeMask)};
  if (auto ec = worker_bus_->set_filters(sdo_filter))
    throw std::runtime_error("cannot set CAN filters: " + ec.message());
  if (auto ec = worker_bus_->set_error_frames(false))
    throw std::runtime_error("cannot turn error frames off: " + ec.message());
  worker_ = std::make_unique<canopen::Master>(*worker_bus_);
  canopen::SdoConfig sdo;
  sdo.timeout = config_.bus.sdo_timeout;
  for (const auto& a : config_.axes) worker_->add_node(static_cast<canopen::NodeId>(a.node), sdo);

  RealtimeOptions rto;
  rto.priority = config_.realtime.priority;
  rto.cpu = config_.realtime.cpu;
  rto.kernel_sync = kernel_sync_.get();
  rto.phase = config::cycle_phase(config_);
  rto.sync_counter = static_cast<std::uint8_t>(config_.bus.sync_counter);
  rt_ = std::make_unique<RealtimeThread>(*cycle_, rto);
  for (const auto& w : rt_->warnings()) log(4, w);
}

// Drive setup over SDO on `bus`: blocking, and it touches nothing of the daemon's, so that a
// node that booted again is configured on its own thread. What it would log comes back with it.
drives::HomingSetup homing_setup(const config::AxisConfig& a) {
  const config::HomingConfig& h = *a.homing;
  const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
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

Configured setup_axis(canopen::Bus& bus, const config::AxisConfig& a, const config::BusConfig& b) {
  Configured out;
  drives::DriveSetupConfig dc;
  dc.node = static_cast<canopen::NodeId>(a.node);
  dc.mode = a.mode;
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
  if (a.quick_stop.deceleration_rad_s2) {
    const double inc_per_rad_s2 = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
    dc.quick_stop_deceleration = static_cast<std::uint32_t>(
        std::clamp(std::round(*a.quick_stop.deceleration_rad_s2 * inc_per_rad_s2), 1.0, 4294967295.0));
  }
  if (a.quick_stop.option_code) dc.quick_stop_option = static_cast<std::int16_t>(*a.quick_stop.option_code);
  dc.brake_output = a.brake.control == config::BrakeConfig::Control::kJouled;
  if (a.homing) dc.homing = homing_setup(a);
  dc.rated_current_ma = static_cast<std::uint32_t>(std::clamp(std::round(a.motor.rated_current_a * 1000.0), 0.0, 4e9));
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
  if (dc.master_node != 0 && !info.supervised) {
    out.notes.emplace_back(4, "axis '" + a.name + "': the drive does not consume jouled's heartbeat (" +
                                  info.supervision_problem + "): it will not stop by itself if jouled dies");
  }
  if (!info.has_rated_current) {
    out.notes.emplace_back(5, "axis '" + a.name +
                                  "': the drive has no motor rated current (0x6075): motor.rated_current " +
                                  std::to_string(a.motor.rated_current_a) + " A scales its current feedback");
  }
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
    out.notes.emplace_back(4, m);
  }
  u.rated_current_a = rated;
  if (info.current_feedback == drives::CurrentFeedback::kTorque) {
    std::vector<std::uint8_t> bytes;
    if (!canopen::sdo_upload(bus, dc.node, drives::od::kMotorRatedTorque, 0, bytes, sdo) && bytes.size() >= 4) {
      u.rated_torque_nm = static_cast<double>(canopen::load_le32(bytes)) / 1000.0;
    }
    out.notes.emplace_back(
        4, "axis '" + a.name +
               "': the drive has no current actual value (0x6078); current is estimated from torque (0x6077)");
  } else if (info.current_feedback == drives::CurrentFeedback::kNone) {
    out.notes.emplace_back(4, "axis '" + a.name +
                                  "': the drive has neither current (0x6078) nor torque (0x6077) actual value: it "
                                  "moves, but its moves' energy is not measured (measured_* null in moves.jsonl)");
  }
  if (const std::string bad = u.validate(); !bad.empty()) throw std::runtime_error("axis '" + a.name + "': " + bad);
  out.current_feedback = info.current_feedback;
  return out;
}

void Daemon::apply(std::size_t i, const Configured& c) {
  const config::AxisConfig& a = config_.axes[i];
  for (const auto& [priority, message] : c.notes) log(priority, message, axis_fields(i));
  units_[i] = c.units;
  current_feedback_[i] = c.current_feedback;
  log(6,
      "axis '" + a.name + "' (node " + std::to_string(a.node) + ", " + std::string(drives::to_string(a.mode)) +
          "): configured",
      axis_fields(i));
}

void Daemon::configure(std::size_t i) { apply(i, setup_axis(*worker_bus_, config_.axes[i], config_.bus)); }

void Daemon::enable_all() {
  Command c;
  c.type = Command::Type::kEnable;
  c.axes = static_cast<AxisMask>((AxisMask{1} << config_.axes.size()) - 1);
  cycle_->submit(c);
  notify_.status("enabling the drives");
  const auto deadline = Clock::now() + kEnableWait;
  std::set<std::size_t> enabled;
  while (enabled.size() < config_.axes.size()) {
    if (Clock::now() > deadline) {
      std::string names;
      for (std::size_t i = 0; i < config_.axes.size(); ++i) {
        if (!enabled.count(i)) names += (names.empty() ? "" : ", ") + config_.axes[i].name;
      }
      throw std::runtime_error("axes not enabled within " + std::to_string(kEnableWait.count()) + " s: " + names);
    }
    Event e;
    while (cycle_->next_event(e)) {
      if (e.type == Event::Type::kEnabled) enabled.insert(e.axis);
      if (e.type == Event::Type::kEnableFailed) {
        throw std::runtime_error("axis '" + config_.axes[e.axis].name + "' cannot be enabled: " +
                                 drives::describe(e.failure, drives::EnablerConfig{}.state_timeout));
      }
      if (e.type == Event::Type::kEmcy) {
        LogFields fields = axis_fields(e.axis, message_id::kEmcy);
        fields.emcy = e.error_code;
        log(4,
            "axis '" + config_.axes[e.axis].name + "': EMCY " + canopen::hex16(e.error_code) + " " +
                canopen::error_code_name(e.error_code),
            fields);
      }
    }
    ::usleep(5000);
  }
}

}  // namespace joule::daemon
