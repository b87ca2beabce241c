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

Daemon::Daemon(config::Config config) : config_(std::move(config)) { log_.use_journal_if_connected(); }

Daemon::~Daemon() {
  if (rt_) rt_->stop();
  if (signal_fd_ >= 0) ::close(signal_fd_);
}

int Daemon::run() {
  for (const auto& w : config_.warnings) log_.log(Priority::kWarning, w);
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
  drives_.resize(config_.axes.size());
  for (std::size_t i = 0; i < config_.axes.size(); ++i) configure(i);
  start_cycle();
  enable_all();
  AxisMask home_now = 0;  // homing: on_start, once every axis is enabled (the loop runs it)
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    if (config_.axes[i].homing && config_.axes[i].homing->on_start) home_now |= AxisMask{1} << i;
  }
  if (home_now != 0) homing_->start(home_now, std::nullopt, nullptr, Clock::now());
  std::string ready = std::to_string(config_.axes.size()) + " axes enabled";
  for (std::size_t b = 0; b < config_.buses.size(); ++b) {
    char one[200];
    std::snprintf(one, sizeof one, "%s SYNC every %.3g ms on %s from %s", b == 0 ? "," : ";",
                  std::chrono::duration<double, std::milli>(config_.buses[b].sync_period).count(),
                  config_.buses[b].interface.c_str(), buses_[b].kernel_sync ? "the kernel (CAN_BCM)" : "user space");
    ready += one;
  }
  log_.log(Priority::kInfo, std::string("ready: ") + ready + ", control socket " + config_.control.socket,
           with_id(message_id::kReady));
  notify_.ready(ready);
  loop();
  return 0;
}

void Daemon::open_logs() {
  make_directories(config_.log.directory);
  moves_ = MoveLog(config_.log.directory + "/moves.jsonl");
  moves_.open();
  std::vector<std::string> interfaces;
  for (const auto& b : config_.buses) interfaces.push_back(b.interface);
  std::vector<std::string> names;
  for (const auto& a : config_.axes) names.push_back(a.name);
  metrics_ = std::make_unique<Metrics>(names, interfaces);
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
  buses_.resize(config_.buses.size());
  for (std::size_t b = 0; b < config_.buses.size(); ++b) {
    const config::BusConfig& bc = config_.buses[b];
    BusLink& link = buses_[b];
    notify_.status("opening " + bc.interface);
    if (bc.simulated()) {
      notify_.status("starting the simulated drives");
      link.simulation = std::make_unique<Simulation>(config_, b);
      log_.log(Priority::kNotice, "bus '" + bc.name + "' is simulated: " + link.simulation->describe());
    }
    link.worker_bus = open_bus(b, false);
    link.rt = open_bus(b, true);
    if (config_.log.trace_candump) link.trace = open_bus(b, false);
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
    if (auto ec = link.rt->set_filters(rt_filters))
      throw std::runtime_error(bc.interface + ": cannot set CAN filters: " + ec.message());
  }
}

// Every bus at once: each is listened to for the same window.
void Daemon::listen_for_other_masters() {
  std::chrono::milliseconds listen{300};
  for (const auto& bc : config_.buses)
    listen = std::max(listen, std::chrono::duration_cast<std::chrono::milliseconds>(3 * bc.sync_period));
  const auto deadline = Clock::now() + listen;
  while (Clock::now() < deadline) {
    for (std::size_t b = 0; b < buses_.size(); ++b) {
      const config::BusConfig& bc = config_.buses[b];
      canopen::Bus& bus = *buses_[b].worker_bus;
      const unsigned own_heartbeat = canopen::cob::heartbeat(static_cast<canopen::NodeId>(bc.master_node_id));
      std::error_code ec;
      if (!bus.wait(std::chrono::milliseconds{10 / static_cast<int>(buses_.size()) + 1}, ec)) continue;
      canopen::ReceivedFrame r;
      for (int i = 0; i < 10000 && bus.receive(r, ec); ++i) {
        const canopen::Frame& f = r.frame;
        if (f.kind() != canopen::FrameKind::kData || f.extended()) continue;
        const std::uint32_t id = f.id();
        const char* what = id == canopen::cob::kSync     ? "a SYNC"
                           : id == canopen::cob::kNmt    ? "an NMT command"
                           : canopen::cob::is_sdo_rx(id) ? "an SDO request"
                           : id == own_heartbeat         ? "a heartbeat from its master_node_id"
                                                         : nullptr;
        if (what == nullptr) continue;
        throw std::runtime_error("another master is on " + bc.interface + ": it sent " + what + " (COB-ID " +
                                 canopen::cob_id_hex(id) +
                                 ") while jouled listened before sending anything; stop it (another jouled? "
                                 "systemctl status jouled), or give this jouled its own bus");
      }
    }
  }
}

// Every bus at once: each bus's nodes are reset and their boot-ups awaited within its own
// boot_timeout, twice at most.
void Daemon::wait_for_boot() {
  const std::size_t n = buses_.size();
  std::vector<std::set<unsigned>> missing(n);
  for (const auto& a : config_.axes) missing[a.bus].insert(a.node);
  auto any_missing = [&] {
    return std::any_of(missing.begin(), missing.end(), [](const auto& m) { return !m.empty(); });
  };
  for (int attempt = 0; attempt < 2 && any_missing(); ++attempt) {
    std::vector<Clock::time_point> deadline(n);
    for (std::size_t b = 0; b < n; ++b) {
      // The master resets the nodes it owns, so each starts from its power-on state.
      for (unsigned node : missing[b]) {
        if (auto ec = buses_[b].worker_bus->send(
                canopen::nmt_frame(canopen::NmtCommand::kResetNode, static_cast<canopen::NodeId>(node)))) {
          throw std::runtime_error("cannot send on " + config_.buses[b].interface + ": " + ec.message());
        }
      }
      deadline[b] = Clock::now() + config_.buses[b].boot_timeout;
    }
    for (bool waiting = true; waiting;) {
      waiting = false;
      for (std::size_t b = 0; b < n; ++b) {
        if (missing[b].empty() || Clock::now() >= deadline[b]) continue;
        waiting = true;
        std::error_code ec;
        if (!buses_[b].worker_bus->wait(std::chrono::milliseconds{20 / static_cast<int>(n) + 1}, ec)) continue;
        canopen::ReceivedFrame r;
        for (int i = 0; i < 10000 && buses_[b].worker_bus->receive(r, ec); ++i) {
          const auto heard = canopen::parse_error_control(r.frame);
          if (heard && heard->state == canopen::NmtState::kBootUp) missing[b].erase(heard->node);
        }
      }
    }
    for (std::size_t b = 0; b < n; ++b) {
      if (!missing[b].empty() && attempt == 0)
        log_.log(Priority::kWarning, "no boot-up yet from " + std::to_string(missing[b].size()) + " node(s) on " +
                                         config_.buses[b].interface + "; resetting them again");
    }
  }
  for (std::size_t b = 0; b < n; ++b) {
    if (missing[b].empty()) continue;
    const config::BusConfig& bc = config_.buses[b];
    std::string nodes;
    for (unsigned node : missing[b]) nodes += (nodes.empty() ? "" : ", ") + std::to_string(node);
    throw std::runtime_error("no boot-up from node " + nodes + " on " + bc.interface + " within " +
                             std::to_string(bc.boot_timeout.count()) +
                             " ms after two NMT resets: check power, wiring, termination, node ids and the bus's "
                             "bitrate (candump " +
                             bc.interface + " shows what is there)");
  }
}

std::unique_ptr<canopen::Bus> Daemon::open_bus(std::size_t bus, bool realtime) const {
  if (buses_[bus].simulation) return buses_[bus].simulation->connect(realtime ? "jouled-rt" : "jouled");
  canopen::SocketCanOptions options;
  // The cycle never waits: a full transmit queue fails its send at once (counted), no retry pause.
  if (realtime) options.tx_retry.max_retries = 0;
  return std::make_unique<canopen::SocketCanBus>(config_.buses[bus].interface, options);
}

double quick_stop_deceleration(const config::AxisConfig& a) noexcept {
  if (a.quick_stop.deceleration_rad_s2) return *a.quick_stop.deceleration_rad_s2;
  return a.limits.motion.has_acceleration() ? a.limits.motion.acceleration : 0.0;
}

AxisSetup axis_setup(const config::AxisConfig& a, const drives::DriveUnits& units,
                     drives::CurrentFeedback current_feedback, bool quick_stop) {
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
  s.feedback_timeout = a.feedback_timeout;
  s.quick_stop = quick_stop;
  s.quick_stop_deceleration_rad_s2 = quick_stop_deceleration(a);
  return s;
}

void Daemon::start_cycle() {
  std::vector<std::unique_ptr<Cycle>> cycles;
  std::vector<std::vector<std::size_t>> axes;
  RealtimeOptions rto;
  rto.priority = config_.realtime.priority;
  rto.cpu = config_.realtime.cpu;
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    const config::BusConfig& bc = config_.buses[b];
    BusLink& link = buses_[b];
    CycleSetup setup;
    setup.period = bc.sync_period;
    setup.master_node = static_cast<canopen::NodeId>(bc.master_node_id);
    setup.master_heartbeat = bc.master_heartbeat;
    axes.push_back(config_.axes_on(b));
    for (std::size_t i : axes.back())
      setup.axes.push_back(
          axis_setup(config_.axes[i], drives_[i].units, drives_[i].current_feedback, drives_[i].quick_stop));
    // What the cycle's socket queued during set-up (jouled's own resets, the boot-ups) is old news.
    {
      canopen::ReceivedFrame old;
      std::error_code ec;
      for (int i = 0; i < 100000 && link.rt->receive(old, ec); ++i) {}
    }
    // The SYNC from the kernel's timer where it can (CAN_BCM), else from the cycle.
    if (bc.sync != config::BusConfig::SyncSource::kUser && !bc.simulated()) {
      try {
        link.kernel_sync = std::make_unique<canopen::KernelSync>(bc.interface);
      } catch (const std::system_error& e) {
        if (bc.sync == config::BusConfig::SyncSource::kKernel) {
          throw std::runtime_error("bus '" + bc.name + "': sync is kernel but " + e.what());
        }
        log_.log(Priority::kWarning,
                 bc.interface + ": SYNC from user space: " + e.what() + "; a late cycle then delays its SYNC");
      }
    }
    setup.kernel_sync = link.kernel_sync != nullptr;
    setup.sync_counter = static_cast<std::uint8_t>(bc.sync_counter);
    cycles.push_back(std::make_unique<Cycle>(*link.rt, setup, config_.log.trace_csv));
    RealtimeLane lane;
    lane.kernel_sync = link.kernel_sync.get();
    lane.phase = config::cycle_phase(config_, b);
    lane.sync_counter = static_cast<std::uint8_t>(bc.sync_counter);
    rto.lanes.push_back(lane);
  }
  machine_ = std::make_unique<Machine>(std::move(cycles), axes, config_.stop_all_on_fault);
  make_components();
  machine_->assume_booted(Clock::now());  // a node silent from now on is lost after its timeout
  for (const auto& a : config_.axes) send_nmt(a.bus, canopen::NmtCommand::kStart, a.node);

  for (std::size_t b = 0; b < buses_.size(); ++b) {
    BusLink& link = buses_[b];
    const std::string& name = config_.buses[b].interface;
    // Only SDO answers reach the worker's socket from now on.
    const std::array<canopen::Filter, 1> sdo_filter{
        canopen::Filter::standard(canopen::cob::kSdoTxBase, canopen::cob::kFunctionCodeMask)};
    if (auto ec = link.worker_bus->set_filters(sdo_filter))
      throw std::runtime_error(name + ": cannot set CAN filters: " + ec.message());
    if (auto ec = link.worker_bus->set_error_frames(false))
      throw std::runtime_error(name + ": cannot turn error frames off: " + ec.message());
    link.worker = std::make_unique<canopen::Master>(*link.worker_bus);
    canopen::SdoConfig sdo;
    sdo.timeout = config_.buses[b].sdo_timeout;
    for (const auto& a : config_.axes) {
      if (a.bus == b) link.worker->add_node(static_cast<canopen::NodeId>(a.node), sdo);
    }
  }
  rt_ = std::make_unique<RealtimeThread>(*machine_, rto);
  for (const auto& w : rt_->warnings()) log_.log(Priority::kWarning, w);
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

namespace {

// What the drive is to be set up with, from the axis and its bus.
drives::DriveSetupConfig drive_setup_config(const config::AxisConfig& a, const config::BusConfig& b) {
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
  if (const double q = quick_stop_deceleration(a); q > 0.0) {
    const double inc_per_rad_s2 = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
    dc.quick_stop_deceleration =
        static_cast<std::uint32_t>(std::clamp(std::round(q * inc_per_rad_s2), 1.0, 4294967295.0));
  }
  // The drive's own window, twice jouled's limit: jouled reacts first while it steers, the drive
  // on its own encoder once nobody does.
  if (a.limits.following_error_rad > 0.0) {
    const double inc_per_rad = a.encoder_increments * a.gear_ratio / (2.0 * std::numbers::pi);
    dc.following_error_window = static_cast<std::uint32_t>(
        std::clamp(std::round(2.0 * a.limits.following_error_rad * inc_per_rad), 1.0, 4294967295.0));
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

void Daemon::apply(std::size_t i, const Configured& c) {
  const config::AxisConfig& a = config_.axes[i];
  for (const auto& [priority, message] : c.notes) log_.log(priority, message, log_.axis_fields(i));
  drives_[i] = c;
  drives_[i].notes.clear();  // logged
  log_.log(Priority::kInfo,
           "axis '" + a.name + "' (node " + std::to_string(a.node) + ", " + std::string(drives::to_string(a.mode)) +
               "): configured",
           log_.axis_fields(i));
}

void Daemon::configure(std::size_t i) {
  apply(i, setup_axis(*buses_[bus_of(i)].worker_bus, config_.axes[i], bus_config(i)));
}

void Daemon::enable_all() {
  Command c;
  c.type = Command::Type::kEnable;
  c.axes = static_cast<AxisMask>((AxisMask{1} << config_.axes.size()) - 1);
  for (int tries = 0; !machine_->submit(c); ++tries) {  // the cycle runs meanwhile: it empties the queue
    if (tries >= 100) throw std::runtime_error("the cycle takes no command (its queue stays full): cannot enable");
    ::usleep(1000);
  }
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
    while (machine_->next_event(e)) {
      if (e.type == Event::Type::kEnabled) enabled.insert(e.axis);
      if (e.type == Event::Type::kEnableFailed) {
        throw std::runtime_error("axis '" + config_.axes[e.axis].name + "' cannot be enabled: " +
                                 drives::describe(e.failure, drives::EnablerConfig{}.state_timeout));
      }
      if (e.type == Event::Type::kEmcy) {
        LogFields fields = log_.axis_fields(e.axis, message_id::kEmcy);
        fields.emcy = e.error_code;
        log_.log(Priority::kWarning,
                 "axis '" + config_.axes[e.axis].name + "': EMCY " + canopen::hex16(e.error_code) + " " +
                     canopen::error_code_name(e.error_code),
                 fields);
      }
    }
    ::usleep(5000);
  }
}

// The worker's components, each with the ports it talks through (after the machine: the cycle
// is their command sink).
void Daemon::make_components() {
  brake_sdo_ = std::make_unique<SdoPort>(
      kBrakeClient, [this](std::size_t axis) -> SdoJobQueue& { return sdo_jobs(axis); },
      [this](std::size_t axis) { return static_cast<canopen::NodeId>(config_.axes[axis].node); });
  brakes_ = std::make_unique<BrakeSequencer>(config_, *machine_, *brake_sdo_, log_);
  brake_sdo_->deliver_to([this](const SdoCompletion& done) { brakes_->written(done); });
  homing_sdo_ = std::make_unique<SdoPort>(
      kHomingClient, [this](std::size_t axis) -> SdoJobQueue& { return sdo_jobs(axis); },
      [this](std::size_t axis) { return static_cast<canopen::NodeId>(config_.axes[axis].node); });
  homing_ = std::make_unique<HomingCoordinator>(
      config_, *machine_, *homing_sdo_, log_, *brakes_,
      [this](ClientId client, const Json& id, const Json& body) { control_service_->reply(client, id, body); });
  tracker_ = std::make_unique<MoveTracker>(
      config_, MoveTracker::Ports{*machine_, log_, moves_, *metrics_,
                                  [this](ClientId client, const Json& id, const Json& body) {
                                    control_service_->reply(client, id, body);
                                  },
                                  [this](const Json& event) { control_service_->broadcast(event); }});
  reconfigurer_ = std::make_unique<Reconfigurer>(
      config_, Reconfigurer::Ports{*machine_, log_,
                                   [this](std::size_t axis, std::shared_ptr<Reconfigurer::Job> job) {
                                     start_setup(axis, std::move(job));
                                   },
                                   [this](std::size_t axis, const Configured& c) { apply(axis, c); },
                                   [this](std::size_t axis) {
                                     const config::AxisConfig& a = config_.axes[axis];
                                     (void)send_nmt(a.bus, canopen::NmtCommand::kStart, a.node);
                                   }});
  reporter_ = std::make_unique<EventReporter>(config_, log_, *metrics_,
                                              [this](const Json& e) { control_service_->broadcast(e); });
  identification_ = std::make_unique<Identification>(
      config_, Identification::Ports{*machine_, *machine_, *machine_, *tracker_, *brakes_, log_,
                                     [this](ClientId client, const Json& id, const Json& body) {
                                       control_service_->reply(client, id, body);
                                     }});
  tracker_->on_ended([this](std::uint32_t move, const std::vector<MoveRecord>& records, const std::string& refused) {
    identification_->on_move_ended(move, records, refused);
  });
  homing_sdo_->deliver_to([this](const SdoCompletion& done) { homing_->written(done, Clock::now()); });
  control_service_ = std::make_unique<ControlService>(
      config_, ControlService::Ports{*machine_, *machine_,
                                     [this](std::size_t bus) -> const Status& { return machine_->bus_status(bus); },
                                     *this, *brakes_, *homing_, *tracker_, *identification_, moves_, log_,
                                     [this](ClientId c, const std::string& line) { control_->send(c, line); },
                                     [this] { return stopping_; }, [this] { return rt_ && rt_->realtime(); }});
}

}  // namespace joule::daemon
