#include "joule/daemon/daemon.hpp"

#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <set>
#include <stdexcept>
#include <thread>

#include "joule/canopen/candump_log.hpp"
#include "joule/canopen/data_type.hpp"
#include "joule/canopen/emcy.hpp"
#include "joule/canopen/little_endian.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/sdo_abort.hpp"
#include "joule/drives/setup.hpp"

namespace joule::daemon {
namespace {

constexpr std::size_t kHistory = 1000;
constexpr auto kLoopTick = std::chrono::milliseconds{10};
constexpr auto kShutdownTimeout = std::chrono::seconds{10};
constexpr auto kEnableWait = std::chrono::seconds{10};

std::string hex4(unsigned v) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%04X", v & 0xFFFF);
  return b;
}

std::string utc_now() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  tm t{};
  gmtime_r(&ts.tv_sec, &t);
  char b[64];
  std::snprintf(b, sizeof b, "%04d-%02d-%02dT%02d:%02d:%02d.%03ldZ", t.tm_year + 1900, t.tm_mon + 1, t.tm_mday, t.tm_hour,
                t.tm_min, t.tm_sec, ts.tv_nsec / 1000000);
  return b;
}

const char* mode_name(drives::StreamMode m) { return m == drives::StreamMode::kCsp ? "csp" : "csv"; }

const char* enable_name(drives::EnableStatus s) {
  switch (s) {
    case drives::EnableStatus::kIdle: return "idle";
    case drives::EnableStatus::kInProgress: return "enabling";
    case drives::EnableStatus::kEnabled: return "enabled";
    case drives::EnableStatus::kFailed: return "failed";
  }
  return "?";
}

// A number, or a string in decimal or 0x hex.
unsigned long parse_unsigned(const nlohmann::json& v, const char* what, unsigned long max) {
  unsigned long out = 0;
  if (v.is_number_unsigned()) {
    out = v.get<unsigned long>();
  } else if (v.is_string()) {
    const std::string s = v.get<std::string>();
    std::size_t end = 0;
    try {
      out = std::stoul(s, &end, 0);
    } catch (const std::logic_error&) {
      end = 0;
    }
    if (end != s.size() || s.empty()) throw std::invalid_argument(std::string(what) + " '" + s + "' is not a number");
  } else {
    throw std::invalid_argument(std::string(what) + " must be a number or a string such as \"0x6041\"");
  }
  if (out > max) throw std::invalid_argument(std::string(what) + " " + std::to_string(out) + " is above " + std::to_string(max));
  return out;
}

std::string to_hex(std::span<const std::uint8_t> bytes) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (std::uint8_t b : bytes) {
    s += d[b >> 4];
    s += d[b & 15];
  }
  return s;
}

std::vector<std::uint8_t> from_hex(const std::string& s) {
  if (s.size() % 2 != 0) throw std::invalid_argument("hex data must have an even number of digits");
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i < s.size(); i += 2) {
    const std::string byte = s.substr(i, 2);
    if (byte.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos) throw std::invalid_argument("'" + byte + "' is not hex");
    out.push_back(static_cast<std::uint8_t>(std::stoul(byte, nullptr, 16)));
  }
  return out;
}

}  // namespace

Daemon::Daemon(config::Config config) : config_(std::move(config)) {}

Daemon::~Daemon() {
  if (rt_) rt_->stop();
  if (signal_fd_ >= 0) ::close(signal_fd_);
}

std::error_code Daemon::send_nmt(canopen::NmtCommand command, unsigned node) {
  if (cycle_) cycle_->expect_own_nmt();  // the cycle hears it and must know it is jouled's
  return worker_bus_->send(canopen::nmt_frame(command, static_cast<canopen::NodeId>(node)));
}

void Daemon::log_limited(int priority, const std::string& key, const std::string& message) {
  std::uint64_t suppressed = 0;
  if (!limiter_.allow(key, Clock::now(), suppressed)) return;
  log(priority, suppressed == 0 ? message : message + " (" + std::to_string(suppressed) + " more like it suppressed)");
}

void Daemon::log(int priority, const std::string& message) {
  // Under systemd the <N> prefix sets the journal priority (sd-daemon(3)); elsewhere, a word.
  if (std::getenv("JOURNAL_STREAM") != nullptr) {
    std::fprintf(stderr, "<%d>%s\n", priority, message.c_str());
  } else {
    const char* word = priority <= 3 ? "error: " : priority == 4 ? "warning: " : "";
    std::fprintf(stderr, "jouled: %s%s\n", word, message.c_str());
  }
  std::fflush(stderr);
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
  make_directories(config_.log.directory);
  moves_log_ = LogFile(config_.log.directory + "/moves.jsonl");
  moves_log_.open();
  if (config_.log.trace_csv) {
    trace_csv_ = LogFile(config_.log.directory + "/trace.csv", trace_csv_header());
    trace_csv_.open();
  }
  if (config_.log.trace_candump) {
    trace_candump_ = LogFile(config_.log.directory + "/bus.log");
    trace_candump_.open();
  }
  {
    std::ifstream old(moves_log_.path());
    std::string line;
    while (std::getline(old, line)) {
      Json j = Json::parse(line, nullptr, false);
      if (j.is_discarded()) continue;
      history_.push_back(std::move(j));
      if (history_.size() > kHistory) history_.pop_front();
    }
  }
  control_ = std::make_unique<ControlServer>(config_.control.socket, config_.control.mode, config_.control.group);
  notify_.status("opening " + config_.bus.interface);

  if (config_.bus.simulated()) {
    notify_.status("starting the simulated drives");
    simulation_ = std::make_unique<Simulation>(config_);
    log(5, "bus.interface is sim: " + simulation_->describe());
  }
  worker_bus_ = open_bus(false);
  rt_bus_ = open_bus(true);
  if (config_.log.trace_candump) trace_bus_ = open_bus(false);
  // The cycle's socket sees what the cycle uses: SYNC and EMCY, the four TPDOs, heartbeats (and
  // error frames), never the SDO traffic of the worker and of commissioning tools.
  const std::array<canopen::Filter, 7> rt_filters{
      canopen::Filter::standard(0x000, 0x7FF), canopen::Filter::standard(0x080, 0x780), canopen::Filter::standard(0x180, 0x780), canopen::Filter::standard(0x280, 0x780),
      canopen::Filter::standard(0x380, 0x780), canopen::Filter::standard(0x480, 0x780), canopen::Filter::standard(0x700, 0x780)};
  if (auto ec = rt_bus_->set_filters(rt_filters)) throw std::runtime_error("cannot set CAN filters: " + ec.message());

  notify_.status("listening for another master");
  listen_for_other_masters();
  notify_.status("waiting for boot-up");
  wait_for_boot();
  units_.resize(config_.axes.size());
  current_actual_.resize(config_.axes.size());
  for (std::size_t i = 0; i < config_.axes.size(); ++i) configure(i);

  CycleSetup setup;
  setup.period = config_.bus.sync_period;
  setup.master_node = static_cast<canopen::NodeId>(config_.bus.master_node_id);
  setup.master_heartbeat = config_.bus.master_heartbeat;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const config::AxisConfig& a = config_.axes[i];
    AxisSetup s;
    s.node = static_cast<canopen::NodeId>(a.node);
    s.mode = a.mode;
    s.units = units_[i];
    s.current_actual = current_actual_[i];
    s.current_mean = a.current_mean_index != 0;
    s.absolute_encoder = a.absolute_encoder;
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
    setup.axes.push_back(s);
  }
  // What the cycle's socket queued during set-up (jouled's own resets, the boot-ups) is old news.
  {
    canopen::ReceivedFrame old;
    std::error_code ec;
    for (int i = 0; i < 100000 && rt_bus_->receive(old, ec); ++i) {
    }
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
  const std::array<canopen::Filter, 1> sdo_filter{canopen::Filter::standard(0x580, 0x780)};
  (void)worker_bus_->set_filters(sdo_filter);
  (void)worker_bus_->set_error_frames(false);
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

  enable_all();
  char ready[200];
  std::snprintf(ready, sizeof ready, "%zu axes enabled, SYNC every %.3g ms on %s from %s", config_.axes.size(),
                std::chrono::duration<double, std::milli>(config_.bus.sync_period).count(), config_.bus.interface.c_str(),
                kernel_sync_ ? "the kernel (CAN_BCM)" : "user space");
  log(6, std::string("ready: ") + ready + ", control socket " + config_.control.socket);
  notify_.ready(ready);
  loop();
  return 0;
}

void Daemon::listen_for_other_masters() {
  const auto listen = std::max<std::chrono::milliseconds>(
      std::chrono::milliseconds{300}, std::chrono::duration_cast<std::chrono::milliseconds>(3 * config_.bus.sync_period));
  const auto deadline = Clock::now() + listen;
  const unsigned own_heartbeat = 0x700 + config_.bus.master_node_id;
  while (Clock::now() < deadline) {
    std::error_code ec;
    if (!worker_bus_->wait(std::chrono::milliseconds{10}, ec)) continue;
    canopen::ReceivedFrame r;
    for (int i = 0; i < 10000 && worker_bus_->receive(r, ec); ++i) {
      const canopen::Frame& f = r.frame;
      if (f.kind() != canopen::FrameKind::kData || f.extended()) continue;
      const std::uint32_t id = f.id();
      const char* what = id == canopen::cob::kSync ? "a SYNC"
                         : id == 0x000               ? "an NMT command"
                         : id > 0x600 && id < 0x680  ? "an SDO request"
                         : id == own_heartbeat       ? "a heartbeat from bus.master_node_id"
                                                     : nullptr;
      if (what == nullptr) continue;
      char b[320];
      std::snprintf(b, sizeof b,
                    "another master is on %s: it sent %s (COB-ID 0x%03X) while jouled listened before sending anything; "
                    "stop it (another jouled? systemctl status jouled), or give this jouled its own bus",
                    config_.bus.interface.c_str(), what, id);
      throw std::runtime_error(b);
    }
  }
}

void Daemon::wait_for_boot() {
  std::set<unsigned> missing;
  for (const auto& a : config_.axes) missing.insert(a.node);
  for (int attempt = 0; attempt < 2 && !missing.empty(); ++attempt) {
    // The master resets the nodes it owns, so each starts from its power-on state.
    for (unsigned n : missing) {
      if (auto ec = worker_bus_->send(canopen::nmt_frame(canopen::NmtCommand::kResetNode, static_cast<canopen::NodeId>(n)))) {
        throw std::runtime_error("cannot send on " + config_.bus.interface + ": " + ec.message());
      }
    }
    const auto deadline = Clock::now() + config_.bus.boot_timeout;
    while (!missing.empty() && Clock::now() < deadline) {
      std::error_code ec;
      if (!worker_bus_->wait(std::chrono::milliseconds{20}, ec)) continue;
      canopen::ReceivedFrame r;
      while (worker_bus_->receive(r, ec)) {
        const canopen::Frame& f = r.frame;
        if (f.kind() == canopen::FrameKind::kData && !f.extended() && f.dlc() == 1 && f[0] == 0 && f.id() > 0x700 && f.id() <= 0x77F) {
          missing.erase(f.id() - 0x700);
        }
      }
    }
    if (!missing.empty() && attempt == 0) log(4, "no boot-up yet from " + std::to_string(missing.size()) + " node(s); resetting them again");
  }
  if (!missing.empty()) {
    std::string nodes;
    for (unsigned n : missing) nodes += (nodes.empty() ? "" : ", ") + std::to_string(n);
    throw std::runtime_error("no boot-up from node " + nodes + " on " + config_.bus.interface + " within " +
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

namespace {

// Drive setup over SDO on `bus`: blocking, and it touches nothing of the daemon's, so that a
// node that booted again is configured on its own thread. What it would log comes back with it.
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
    out.notes.emplace_back(4, "axis '" + a.name + "': the drive does not consume jouled's heartbeat (" + info.supervision_problem +
                                  "): it will not stop by itself if jouled dies");
  }
  double rated = info.rated_current_ma / 1000.0;
  if (rated <= 0) rated = a.motor.rated_current_a;
  if (rated <= 0) {
    throw std::runtime_error("axis '" + a.name + "': node " + std::to_string(a.node) +
                             " reports rated current 0 (0x6075) and motor.rated_current is not set: the current feedback cannot be scaled");
  }
  if (a.motor.rated_current_a > 0 && std::abs(a.motor.rated_current_a - rated) > 0.01 * rated) {
    char m[200];
    std::snprintf(m, sizeof m, "axis '%s': motor.rated_current %.4g A differs from the drive's 0x6075 %.4g A; the drive's value scales the feedback",
                  a.name.c_str(), a.motor.rated_current_a, rated);
    out.notes.emplace_back(4, m);
  }
  u.rated_current_a = rated;
  if (!info.has_current_actual) {
    std::vector<std::uint8_t> bytes;
    if (!canopen::sdo_upload(bus, dc.node, 0x6076, 0, bytes, sdo) && bytes.size() >= 4) {
      u.rated_torque_nm = static_cast<double>(canopen::load_le32(bytes)) / 1000.0;
    }
    out.notes.emplace_back(4, "axis '" + a.name + "': the drive has no current actual value (0x6078); current is estimated from torque (0x6077)");
  }
  if (const std::string bad = u.validate(); !bad.empty()) throw std::runtime_error("axis '" + a.name + "': " + bad);
  out.current_actual = info.has_current_actual;
  return out;
}

}  // namespace

void Daemon::apply(std::size_t i, const Configured& c) {
  const config::AxisConfig& a = config_.axes[i];
  for (const auto& [priority, message] : c.notes) log(priority, message);
  units_[i] = c.units;
  current_actual_[i] = c.current_actual;
  log(6, "axis '" + a.name + "' (node " + std::to_string(a.node) + ", " + mode_name(a.mode) + "): configured");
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
      if (e.type == Event::Type::kEmcy) log(4, "axis '" + config_.axes[e.axis].name + "': EMCY " + hex4(e.error_code) + " " + canopen::error_code_name(e.error_code));
    }
    ::usleep(5000);
  }
}

// A node that booted again is configured again, on a thread of its own with its own socket (its
// ~25 SDO transfers would stall the control socket and the watchdog); clients' SDO jobs for that
// node wait until it is done. A failure (another master, a drive still starting) is retried with
// a growing pause (0.5 s doubling to 30 s) and each attempt logged.
void Daemon::retry_reconfigurations() {
  const auto now = Clock::now();
  for (auto it = reconfigure_.begin(); it != reconfigure_.end();) {
    Reconfigure& r = it->second;
    const std::size_t axis = it->first;
    const config::AxisConfig& a = config_.axes[axis];
    const std::string who = "axis '" + a.name + "' (node " + std::to_string(a.node) + ")";
    if (!r.job) {
      if (now >= r.next) {
        ++r.attempts;
        r.job = std::make_shared<ReconfigureJob>();
        std::unique_ptr<canopen::Bus> bus;
        try {
          bus = open_bus(false);
          const std::array<canopen::Filter, 1> answers{canopen::Filter::standard(0x580U + a.node)};
          if (auto ec = bus->set_filters(answers)) throw std::runtime_error("cannot set its CAN filter: " + ec.message());
          (void)bus->set_error_frames(false);
        } catch (const std::exception& e) {
          r.job->error = e.what();
          r.job->done.store(true, std::memory_order_release);
        }
        if (bus) {
          // The thread owns copies of what it needs and the job's state: it may outlive the loop.
          std::thread([job = r.job, bus = std::move(bus), axis_config = a, bus_config = config_.bus]() mutable {
            try {
              job->result = setup_axis(*bus, axis_config, bus_config);
            } catch (const std::exception& e) {
              job->error = e.what();
            }
            job->done.store(true, std::memory_order_release);
          }).detach();
        }
      }
      ++it;
      continue;
    }
    if (!r.job->done.load(std::memory_order_acquire)) {
      ++it;
      continue;
    }
    const std::shared_ptr<ReconfigureJob> job = std::move(r.job);
    r.job.reset();
    if (r.again) {
      r.again = false;
      r.next = now;  // at once, on the next pass
      ++it;
      continue;
    }
    if (job->error.empty()) {
      apply(axis, job->result);
      send_nmt(canopen::NmtCommand::kStart, a.node);
      Command c;
      c.type = Command::Type::kEnable;
      c.axes = AxisMask{1} << axis;
      cycle_->submit(c);
      if (r.attempts > 1) log(5, who + ": configured again after " + std::to_string(r.attempts) + " attempts");
      it = reconfigure_.erase(it);
    } else {
      log(3, who + ": reconfiguration failed (attempt " + std::to_string(r.attempts) + "): " + job->error + "; next in " +
                 std::to_string(r.delay.count()) + " ms");
      r.next = now + r.delay;
      r.delay = std::min(2 * r.delay, std::chrono::milliseconds{30000});
      ++it;
    }
  }
}

// The cycle's socket, as the cycle copied its counters: error-passive and bus-off episodes and
// failed sends are named in the log (rate limited), not only counted in status.
void Daemon::report_bus_health() {
  const canopen::BusStats& s = cycle_->status().bus_stats;
  const std::string& bus = config_.bus.interface;
  if (s.error_passive > seen_bus_.error_passive) {
    log_limited(4, "passive", bus + ": the CAN controller is error-passive (" + std::to_string(s.error_passive) +
                                   " times so far): check termination, wiring and bit rate");
  }
  if (s.error_warning > seen_bus_.error_warning) {
    log_limited(5, "warning", bus + ": the CAN controller reached its error warning level");
  }
  if (s.tx_failed > seen_bus_.tx_failed) {
    log_limited(4, "tx", bus + ": " + std::to_string(s.tx_failed - seen_bus_.tx_failed) + " frames could not be sent (" +
                              std::to_string(s.tx_failed) + " so far): the transmit queue is full or the bus is down");
  }
  seen_bus_ = s;
}

void Daemon::loop() {
  std::vector<pollfd> fds;
  while (!stopped_) {
    fds.clear();
    fds.push_back({signal_fd_, POLLIN, 0});
    fds.push_back({worker_bus_->native_handle(), POLLIN, 0});
    if (trace_bus_) fds.push_back({trace_bus_->native_handle(), POLLIN, 0});
    control_->add_pollfds(fds);
    (void)::poll(fds.data(), fds.size(), static_cast<int>(kLoopTick.count()));
    if (fds[0].revents) handle_signals();
    worker_->process(Clock::now());
    run_sdo_jobs();
    control_->handle(fds, *this);
    handle_events();
    if (!stopping_) retry_reconfigurations();
    report_bus_health();
    drain_traces();
    check_waiters();
    send_watch_updates();
    update_notify();
    if (stopping_ && (cycle_->shutdown_complete() || Clock::now() > stop_deadline_)) {
      handle_events();
      stopped_ = true;
    }
  }
  rt_->stop();
  // A setup still running on its thread uses the bus (the simulated one lives in this object):
  // given a bounded time to end.
  for (int i = 0; i < 300 && std::any_of(reconfigure_.begin(), reconfigure_.end(), [](const auto& r) {
                    return r.second.job && !r.second.job->done.load(std::memory_order_acquire);
                  });
       ++i) {
    ::usleep(10000);
  }
  handle_events();
  drain_traces();
  for (auto& [id, f] : in_flight_) {
    if (f.client) reply(*f.client, f.request_id, {{"ok", false}, {"error", "jouled stopped before the move ended"}});
  }
  moves_log_.close();
  trace_csv_.close();
  trace_candump_.close();
  log(6, "stopped: drives disabled");
}

void Daemon::handle_signals() {
  signalfd_siginfo si{};
  while (::read(signal_fd_, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
    if (si.ssi_signo == SIGHUP) {
      moves_log_.reopen();
      if (trace_csv_.is_open()) trace_csv_.reopen();
      if (trace_candump_.is_open()) trace_candump_.reopen();
      log(6, "SIGHUP: logs reopened");
    } else if (!stopping_) {
      stopping_ = true;
      stop_deadline_ = Clock::now() + kShutdownTimeout;
      notify_.stopping("ramping down and disabling the drives");
      log(6, "stopping: ramping moving axes down and disabling the drives");
      Command c;
      c.type = Command::Type::kShutdown;
      cycle_->submit(c);
    }
  }
}

void Daemon::update_notify() {
  notify_.flush();
  const Status& s = cycle_->status();
  const auto now = Clock::now();
  if (const auto interval = notify_.watchdog_interval()) {
    // WATCHDOG=1 only while the cycle makes progress: a stuck RT thread lets systemd restart us.
    if (now - last_watchdog_ >= *interval && s.cycle != watchdog_cycle_) {
      notify_.watchdog();
      last_watchdog_ = now;
      watchdog_cycle_ = s.cycle;
    }
  }
  if (now < next_status_ || stopping_) return;
  next_status_ = now + std::chrono::seconds{1};
  unsigned enabled = 0, moving = 0, faults = 0, lost = 0;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    enabled += a.state == drives::State::kOperationEnabled;
    moving += a.phase != Phase::kHolding;
    faults += a.state == drives::State::kFault;
    lost += a.lost;
  }
  char b[200];
  std::snprintf(b, sizeof b, "%u/%zu axes enabled, %u moving, %u fault, %u lost; worst latency %lld us, %llu overruns", enabled,
                config_.axes.size(), moving, faults, lost, static_cast<long long>(s.stats.worst_latency_ns / 1000),
                static_cast<unsigned long long>(s.stats.overruns));
  notify_.status(b);
}

void Daemon::drain_traces() {
  TraceSample t;
  bool any = false;
  while (cycle_->next_trace(t)) {
    trace_csv_.write(trace_csv_row(t, config_.axes[t.axis].name));
    any = true;
  }
  if (any) std::fflush(nullptr);
  if (trace_bus_) {
    canopen::ReceivedFrame r;
    std::error_code ec;
    while (trace_bus_->receive(r, ec)) {
      canopen::LogEntry e;
      e.timestamp = r.timestamp;
      e.interface = config_.bus.interface;
      e.frame = r.frame;
      trace_candump_.write(canopen::format_log_line(e));
    }
  }
}

void Daemon::handle_events() {
  Event e;
  while (cycle_->next_event(e)) handle_event(e);
}

void Daemon::handle_event(const Event& e) {
  const std::string name = e.type == Event::Type::kShutdownComplete || e.type == Event::Type::kMoveRefused ? "" : config_.axes[e.axis].name;
  const std::string who = "axis '" + name + "' (node " + (name.empty() ? "?" : std::to_string(config_.axes[e.axis].node)) + ")";
  switch (e.type) {
    case Event::Type::kMoveFinished: finish_record(e); break;
    case Event::Type::kMoveRefused: {
      auto it = in_flight_.find(e.move_id);
      if (it == in_flight_.end()) break;
      const std::string why = "move refused by the cycle: axis '" + config_.axes[e.axis].name + "': " + std::string(to_string(e.reason));
      if (it->second.client) reply(*it->second.client, it->second.request_id, {{"ok", false}, {"error", why}});
      in_flight_.erase(it);
      break;
    }
    case Event::Type::kEnabled:
      log(6, who + ": Operation Enabled");
      broadcast({{"event", "enabled"}, {"axis", name}});
      break;
    case Event::Type::kEnableFailed: {
      const std::string why = drives::describe(e.failure, drives::EnablerConfig{}.state_timeout);
      log(3, who + ": cannot be enabled: " + why);
      broadcast({{"event", "enable-failed"}, {"axis", name}, {"error", why}});
      break;
    }
    case Event::Type::kDriveFault:
      log_limited(3, "fault " + name, who + ": drive fault, error code " + hex4(e.error_code) + " " + canopen::error_code_name(e.error_code) +
                 "; the other axes ramp down");
      broadcast({{"event", "fault"}, {"axis", name}, {"error_code", hex4(e.error_code)}, {"error", canopen::error_code_name(e.error_code)}});
      break;
    case Event::Type::kEmcy:
      log_limited(e.error_code == 0 ? 6 : 4, "emcy " + name, who + ": EMCY " + hex4(e.error_code) + " " + canopen::error_code_name(e.error_code) +
                                         ", error register 0x" + hex4(e.error_register).substr(4));
      broadcast({{"event", "emcy"}, {"axis", name}, {"error_code", hex4(e.error_code)}, {"error", canopen::error_code_name(e.error_code)}});
      break;
    case Event::Type::kHeartbeatLost:
      log(3, who + ": heartbeat lost; the axis refuses moves until it returns, the others ramp down");
      broadcast({{"event", "heartbeat-lost"}, {"axis", name}});
      break;
    case Event::Type::kHeartbeatRecovered:
      log(6, who + ": heartbeat back");
      broadcast({{"event", "heartbeat-recovered"}, {"axis", name}});
      break;
    case Event::Type::kBooted:
      if (stopping_) break;
      log(4, who + ": booted again (reset or power cycle); configuring it again");
      if (auto it = reconfigure_.find(e.axis); it != reconfigure_.end()) {
        if (it->second.job) it->second.again = true;  // what the running setup did is lost with the reboot
      } else {
        reconfigure_[e.axis] = Reconfigure{Clock::now(), std::chrono::milliseconds{500}, 0, nullptr};
      }
      retry_reconfigurations();
      break;
    case Event::Type::kFeedbackRejected: {
      const std::string why(drives::to_string(static_cast<drives::FeedbackFault>(e.error_code)));
      log_limited(4, "feedback " + name, who + ": feedback rejected (" + why + "; " + std::to_string(e.move_id) +
                                               " so far): not used, never sent back; a moving axis is stopped");
      broadcast({{"event", "feedback-rejected"}, {"axis", name}, {"error", why}, {"count", e.move_id}});
      break;
    }
    case Event::Type::kLeftEnabled: {
      const std::string state(drives::to_string(drives::decode_state(e.error_code)));
      log_limited(4, "left " + name, who + ": left Operation Enabled (statusword " + hex4(e.error_code) + ", " + state + ")");
      broadcast({{"event", "left-enabled"}, {"axis", name}, {"state", state}});
      break;
    }
    case Event::Type::kPositionJump: {
      char b[240];
      std::snprintf(b, sizeof b, "%s: the drive's position changed from %.6g to %.6g rad (a reboot or a rehoming: an encoder "
                    "that is not absolute counts from a new origin); check the position before the next move", who.c_str(),
                    e.measurement.start_position_rad, e.measurement.final_position_rad);
      log(4, b);
      broadcast({{"event", "position-jump"}, {"axis", name}, {"from_rad", e.measurement.start_position_rad},
                 {"to_rad", e.measurement.final_position_rad}});
      break;
    }
    case Event::Type::kBusChanged: {
      const auto state = static_cast<BusState>(e.error_code);
      const std::string& bus = config_.bus.interface;
      if (state == BusState::kUp) {
        log(5, bus + " is up again; enable or fault-reset the axes that stopped before moving them");
      } else {
        log(2, bus + (state == BusState::kDown ? " is down" : " is bus-off") +
                   ": every move ended, moves are refused until it returns (check the link, the wiring, termination)");
      }
      broadcast({{"event", "bus"}, {"interface", bus}, {"state", std::string(to_string(state))}});
      break;
    }
    case Event::Type::kOtherMaster: {
      char b[200];
      std::snprintf(b, sizeof b, "another master on %s: %s (COB-ID 0x%03X) that jouled did not send; every moving axis ramps down. "
                    "One bus has one master: stop the other one", config_.bus.interface.c_str(),
                    e.error_code == 0x080 ? "a SYNC" : "an NMT command", e.error_code);
      log_limited(2, "other master", b);
      broadcast({{"event", "other-master"}, {"cob_id", e.error_code}});
      break;
    }
    case Event::Type::kShutdownComplete: break;
  }
}

void Daemon::finish_record(const Event& e) {
  auto it = in_flight_.find(e.move_id);
  if (it == in_flight_.end()) return;
  InFlight& f = it->second;
  for (std::size_t k = 0; k < f.plan.axes.size(); ++k) {
    const PlannedAxis& p = f.plan.axes[k];
    if (p.index != e.axis) continue;
    const MoveMeasurement& m = e.measurement;
    const profiles::Timing& t = p.plan.profile.timing();
    Json r = {{"move", e.move_id},
              {"axis", p.name},
              {"node_id", p.node},
              {"profile", std::string(profiles::to_string(p.plan.profile.kind()))},
              {"timing", p.timing},
              {"x1", t.x1},
              {"x2", t.x2},
              {"r2", t.r2},
              {"m", p.plan.profile.m()},
              {"theta_rad", p.plan.profile.theta()},
              {"duration_s", p.plan.profile.duration()},
              {"start_rad", p.start_rad},
              {"target_rad", p.target_rad},
              {"predicted_copper_j", p.predicted.copper_j},
              {"predicted_electrical_j", p.predicted.electrical_j},
              {"predicted_peak_current_a", p.peak_current_a},
              {"measured_copper_j", m.copper_j},
              {"measured_mechanical_j", m.mechanical_j},
              {"measured_electrical_j", m.electrical_j},
              {"measured_electrical_noregen_j", m.electrical_noregen_j},
              {"measured_copper_j_uncertainty", m.copper_uncertainty_j},
              {"measured_mechanical_j_uncertainty", m.mechanical_uncertainty_j},
              {"measured_electrical_j_uncertainty", m.electrical_uncertainty_j},
              {"measured_electrical_noregen_j_uncertainty", m.electrical_noregen_uncertainty_j},
              {"feedback_samples", m.intervals},
              {"feedback_faults", m.feedback_faults},
              {"measured_energy_reliable", m.feedback_faults == 0},
              {"peak_current_a", m.peak_current_a},
              {"max_following_error_rad", m.max_following_error_rad},
              {"final_position_rad", m.final_position_rad},
              {"settled", m.settled},
              {"elapsed_s", m.elapsed_s},
              {"result", std::string(to_string(e.result))},
              {"started_at", f.started_at},
              {"finished_at", utc_now()}};
    if (e.reason == Reason::kBusDown) {
      r["reason"] = config_.bus.interface + (cycle_->status().bus == BusState::kBusOff ? " is bus-off" : " is down");
    } else if (e.reason != Reason::kNone) {
      r["reason"] = std::string(to_string(e.reason));
    }
    if (e.error_code != 0) {
      r["emcy_code"] = hex4(e.error_code);
      r["emcy"] = canopen::error_code_name(e.error_code);
    }
    if (p.plan.notes != 0) r["note"] = p.plan.note();
    f.records[k] = std::move(r);
  }
  for (const auto& r : f.records) {
    if (!r) return;
  }
  Json all = Json::array();
  for (auto& r : f.records) {
    (void)moves_log_.write(r->dump());  // a failure is reported once the move's lines are synced
    history_.push_back(*r);
    if (history_.size() > kHistory) history_.pop_front();
    char b[300];
    std::snprintf(b, sizeof b, "move %u %s: %s, copper %.4g J measured, %.4g J predicted, %.3g s", e.move_id,
                  (*r)["axis"].get<std::string>().c_str(), (*r)["result"].get<std::string>().c_str(), (*r)["measured_copper_j"].get<double>(),
                  (*r)["predicted_copper_j"].get<double>(), (*r)["elapsed_s"].get<double>());
    log(6, b);
    all.push_back(std::move(*r));
  }
  if (const std::error_code ec = moves_log_.sync()) {
    log_limited(3, "moves.jsonl", "cannot write " + moves_log_.path() + ": " + ec.message() + "; " +
                                      std::to_string(moves_log_.held()) +
                                      " lines held in memory and written when it can take them (joulectl energy has the records)");
  }
  broadcast({{"event", "move"}, {"move", e.move_id}, {"records", all}});
  if (f.client) {
    bool completed = true;
    for (const auto& r : all) completed = completed && r["result"] == "completed";
    reply(*f.client, f.request_id, {{"ok", completed}, {"move", e.move_id}, {"records", all}}
                                   );
  }
  in_flight_.erase(it);
}

void Daemon::reply(ClientId client, const Json& id, Json body) {
  Json out = Json::object();
  if (!id.is_null()) out["id"] = id;
  for (auto& [k, v] : body.items()) out[k] = v;
  control_->send(client, out.dump(-1, ' ', false, Json::error_handler_t::replace));
}

void Daemon::broadcast(const Json& event) {
  for (const auto& [client, w] : watchers_) {
    Json e = event;
    if (!w.first.is_null()) e["id"] = w.first;
    control_->send(client, e.dump(-1, ' ', false, Json::error_handler_t::replace));
  }
}

void Daemon::on_oversized(ClientId client) {
  reply(client, nullptr, {{"ok", false}, {"error", "request longer than " + std::to_string(ControlServer::kMaxLine) + " bytes: discarded"}});
}

void Daemon::on_close(ClientId client) {
  watchers_.erase(client);
  for (auto& [id, f] : in_flight_) {
    if (f.client == client) f.client.reset();
  }
  std::erase_if(waiters_, [&](const Waiter& w) { return w.client == client; });
  for (auto& [node, jobs] : sdo_jobs_) {
    // A job already on the bus finishes; the others are dropped.
    std::erase_if(jobs, [&](const SdoJob& j) { return j.client == client && !j.started; });
  }
}

void Daemon::on_line(ClientId client, std::string_view line) {
  if (line.find_first_not_of(" \t") == std::string_view::npos) return;
  Json request = Json::parse(line, nullptr, false);
  if (request.is_discarded()) {
    reply(client, nullptr, {{"ok", false}, {"error", "not JSON: expected one object per line, e.g. {\"id\":1,\"cmd\":\"status\"}"}});
    return;
  }
  if (!request.is_object()) {
    reply(client, nullptr, {{"ok", false}, {"error", "a request must be a JSON object"}});
    return;
  }
  const Json id = request.contains("id") ? request["id"] : Json();
  bool deferred = false;
  Json body;
  try {
    body = dispatch(client, request, deferred);
  } catch (const MoveRefused& e) {
    body = {{"ok", false}, {"error", e.what()}};
    if (e.minimum_duration_s()) body["minimum_duration_s"] = *e.minimum_duration_s();
    if (!e.binding_limit().empty()) body["binding_limit"] = e.binding_limit();
  } catch (const std::exception& e) {
    body = {{"ok", false}, {"error", e.what()}};
  }
  if (!deferred) reply(client, id, std::move(body));
}

Daemon::Json Daemon::dispatch(ClientId client, const Json& r, bool& deferred) {
  if (!r.contains("cmd") || !r["cmd"].is_string()) {
    throw std::invalid_argument("missing \"cmd\": status, enable, disable, move, stop, fault-reset, energy, watch, unwatch, nmt, sdo-read, sdo-write");
  }
  const std::string cmd = r["cmd"].get<std::string>();
  if (stopping_ && cmd != "status" && cmd != "energy" && cmd != "watch" && cmd != "unwatch") {
    throw std::runtime_error("jouled is stopping");
  }
  if (cmd == "status") return status_json();
  if (cmd == "move") return cmd_move(client, r, deferred);
  if (cmd == "stop") return cmd_axes_command(client, r, Command::Type::kStop, deferred);
  if (cmd == "enable") return cmd_axes_command(client, r, Command::Type::kEnable, deferred);
  if (cmd == "disable") return cmd_axes_command(client, r, Command::Type::kDisable, deferred);
  if (cmd == "fault-reset") return cmd_axes_command(client, r, Command::Type::kFaultReset, deferred);
  if (cmd == "confirm-position") {
    Command c;
    c.type = Command::Type::kConfirmPosition;
    c.axes = axes_of(r);
    if (!cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
    for (std::size_t i = 0; i < config_.axes.size(); ++i) {
      if (c.axes & (AxisMask{1} << i)) log(5, "axis '" + config_.axes[i].name + "': position confirmed by a client");
    }
    return {{"ok", true}};
  }
  if (cmd == "energy") return cmd_energy(r);
  if (cmd == "nmt") return cmd_nmt(r);
  if (cmd == "sdo-read") return cmd_sdo(client, r, true, deferred);
  if (cmd == "sdo-write") return cmd_sdo(client, r, false, deferred);
  if (cmd == "watch") {
    unsigned long ms = r.contains("period_ms") ? parse_unsigned(r["period_ms"], "period_ms", 60000) : 200;
    if (ms < 10) ms = 10;
    watchers_[client] = {r.contains("id") ? r["id"] : Json(), std::chrono::milliseconds{ms}};
    return {{"ok", true}, {"watching", true}, {"period_ms", ms}};
  }
  if (cmd == "unwatch") {
    watchers_.erase(client);
    return {{"ok", true}, {"watching", false}};
  }
  throw std::invalid_argument("unknown cmd '" + cmd + "': status, enable, disable, move, stop, fault-reset, energy, watch, unwatch, nmt, sdo-read, sdo-write");
}

AxisMask Daemon::axes_of(const Json& r) const {
  const AxisMask all = static_cast<AxisMask>((AxisMask{1} << config_.axes.size()) - 1);
  if (!r.contains("axes") || r["axes"].is_null()) return all;
  const Json& list = r["axes"];
  if (!list.is_array()) throw std::invalid_argument("\"axes\" must be a list of axis names");
  if (list.empty()) return all;
  AxisMask m = 0;
  for (const Json& n : list) {
    if (!n.is_string()) throw std::invalid_argument("\"axes\" must be a list of axis names");
    bool found = false;
    for (std::size_t i = 0; i < config_.axes.size(); ++i) {
      if (config_.axes[i].name == n.get<std::string>()) {
        m |= AxisMask{1} << i;
        found = true;
      }
    }
    if (!found) throw std::invalid_argument("unknown axis '" + n.get<std::string>() + "'");
  }
  return m;
}

Daemon::Json Daemon::cmd_axes_command(ClientId client, const Json& r, Command::Type type, bool& deferred) {
  Command c;
  c.type = type;
  c.axes = axes_of(r);
  if (!cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  const bool wait = !r.contains("wait") || r["wait"] != false;
  if (!wait) return {{"ok", true}};
  Waiter w{type == Command::Type::kDisable ? Waiter::Kind::kDisabled
           : type == Command::Type::kStop  ? Waiter::Kind::kHolding
                                           : Waiter::Kind::kEnabled,
           client, r.contains("id") ? r["id"] : Json(), c.axes, Clock::now() + kEnableWait};
  waiters_.push_back(w);
  deferred = true;
  return {};
}

void Daemon::check_waiters() {
  if (waiters_.empty()) return;
  const Status& s = cycle_->status();
  const auto now = Clock::now();
  std::erase_if(waiters_, [&](const Waiter& w) {
    bool done = true;
    std::string failure;
    for (std::size_t i = 0; i < config_.axes.size(); ++i) {
      if ((w.axes & (AxisMask{1} << i)) == 0) continue;
      const AxisStatus& a = s.axes[i];
      switch (w.kind) {
        case Waiter::Kind::kEnabled:
          if (a.enable == drives::EnableStatus::kFailed) failure = "axis '" + config_.axes[i].name + "' cannot be enabled (state " + std::string(drives::to_string(a.state)) + ", error code " + hex4(a.last_error_code) + ")";
          done = done && a.state == drives::State::kOperationEnabled && a.enable == drives::EnableStatus::kEnabled;
          break;
        case Waiter::Kind::kDisabled: done = done && a.state != drives::State::kOperationEnabled; break;
        case Waiter::Kind::kHolding: done = done && a.phase == Phase::kHolding; break;
      }
    }
    if (!failure.empty()) {
      reply(w.client, w.id, {{"ok", false}, {"error", failure}});
      return true;
    }
    if (done) {
      reply(w.client, w.id, {{"ok", true}});
      return true;
    }
    if (now > w.deadline) {
      reply(w.client, w.id, {{"ok", false}, {"error", "timed out waiting for the axes"}});
      return true;
    }
    return false;
  });
}

Daemon::Json Daemon::cmd_move(ClientId client, const Json& r, bool& deferred) {
  MoveRequest m;
  if (!r.contains("targets") || !r["targets"].is_object() || r["targets"].empty()) {
    throw std::invalid_argument("move needs \"targets\": {\"axis\": position_rad, ...}");
  }
  for (auto& [name, v] : r["targets"].items()) {
    if (!v.is_number()) throw std::invalid_argument("target of '" + name + "' must be a number (rad)");
    m.targets.push_back({name, v.get<double>()});
  }
  m.relative = r.value("relative", false);
  if (r.contains("duration")) {
    const Json& d = r["duration"];
    if (d.is_number()) m.duration_s = d.get<double>();
    else if (!(d.is_string() && d.get<std::string>() == "auto")) throw std::invalid_argument("duration must be seconds or \"auto\"");
  }
  if (r.contains("deadline")) {
    if (!r["deadline"].is_number()) throw std::invalid_argument("deadline must be seconds");
    m.deadline_s = r["deadline"].get<double>();
    if (!(*m.deadline_s > 0) || !std::isfinite(*m.deadline_s)) throw std::invalid_argument("deadline must be > 0 s");
  }
  if (r.contains("profile")) {
    if (!r["profile"].is_string()) throw std::invalid_argument("profile must be a name");
    const auto k = profiles::parse_kind(r["profile"].get<std::string>());
    if (!k) throw std::invalid_argument("profile '" + r["profile"].get<std::string>() + "': expected parabolic, trapezoid, quadratic-spline, s-curve, as-curve or optimal");
    m.kind = *k;
  }
  if (r.contains("timing")) {
    const Json& t = r["timing"];
    if (t == "optimal") m.timing_mode = profiles::TimingMode::kOptimal;
    else if (t == "paper") m.timing_mode = profiles::TimingMode::kPaper;
    else if (t.is_object()) {
      profiles::Timing tm;
      for (auto& [k, v] : t.items()) {
        if (!v.is_number()) throw std::invalid_argument("timing." + k + " must be a number");
        if (k == "x1") tm.x1 = v.get<double>();
        else if (k == "x2") tm.x2 = v.get<double>();
        else if (k == "r2") tm.r2 = v.get<double>();
        else throw std::invalid_argument("timing: unknown key '" + k + "' (x1, x2, r2)");
      }
      m.timing = tm;
    } else {
      throw std::invalid_argument("timing must be \"optimal\", \"paper\" or {\"x1\":..,\"x2\":..,\"r2\":..}");
    }
  }
  if (r.contains("limits")) {
    if (!r["limits"].is_object()) throw std::invalid_argument("limits must be an object");
    for (auto& [k, v] : r["limits"].items()) {
      if (!v.is_number()) throw std::invalid_argument("limits." + k + " must be a number");
      if (k == "velocity") m.limits.velocity = v.get<double>();
      else if (k == "acceleration") m.limits.acceleration = v.get<double>();
      else if (k == "jerk") m.limits.jerk = v.get<double>();
      else throw std::invalid_argument("limits: unknown key '" + k + "' (velocity, acceleration, jerk)");
    }
  }
  PlannedMove plan = plan_move(config_, cycle_->status(), m);
  const std::uint32_t id = next_move_id_++;
  const Command c = move_command(plan, id);
  if (!cycle_->submit(c)) throw std::runtime_error("the cycle's command queue is full; try again");
  Json axes = Json::array();
  for (const PlannedAxis& p : plan.axes) {
    const profiles::Timing& t = p.plan.profile.timing();
    Json a = {{"axis", p.name}, {"profile", std::string(profiles::to_string(p.plan.profile.kind()))}, {"timing", p.timing},
              {"x1", t.x1}, {"x2", t.x2}, {"r2", t.r2}, {"m", p.plan.profile.m()}, {"theta_rad", p.plan.profile.theta()},
              {"start_rad", p.start_rad}, {"target_rad", p.target_rad}, {"predicted_copper_j", p.predicted.copper_j},
              {"predicted_electrical_j", p.predicted.electrical_j}, {"predicted_peak_current_a", p.peak_current_a}};
    if (p.plan.notes != 0) a["note"] = p.plan.note();
    axes.push_back(std::move(a));
  }
  const bool wait = r.value("wait", false);
  InFlight f{std::move(plan), std::nullopt, r.contains("id") ? r["id"] : Json(), {}, utc_now()};
  f.records.resize(f.plan.axes.size());
  Json accepted = {{"ok", true}, {"move", id}, {"duration_s", f.plan.duration_s}, {"deadline_bound", f.plan.deadline_bound}, {"axes", axes}};
  if (wait) {
    f.client = client;
    deferred = true;
    // The plan goes out with the final answer too, so the waiting client sees both.
    reply(client, f.request_id, {{"ok", true}, {"accepted", true}, {"move", id}, {"duration_s", f.plan.duration_s}, {"axes", axes}});
  }
  in_flight_.emplace(id, std::move(f));
  return accepted;
}

Daemon::Json Daemon::cmd_energy(const Json& r) {
  std::size_t last = r.contains("last") ? parse_unsigned(r["last"], "last", kHistory) : 10;
  Json out = Json::array();
  const std::size_t from = history_.size() > last ? history_.size() - last : 0;
  for (std::size_t i = from; i < history_.size(); ++i) out.push_back(history_[i]);
  const Status& s = cycle_->status();
  Json totals = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    totals.push_back({{"axis", config_.axes[i].name}, {"copper_j", s.axes[i].copper_j}, {"electrical_j", s.axes[i].electrical_j}});
  }
  return {{"ok", true}, {"moves", out}, {"since_start", totals}};
}

Daemon::Json Daemon::cmd_nmt(const Json& r) {
  const std::string c = r.value("command", "");
  canopen::NmtCommand cmd;
  if (c == "start") cmd = canopen::NmtCommand::kStart;
  else if (c == "stop") cmd = canopen::NmtCommand::kStop;
  else if (c == "preop") cmd = canopen::NmtCommand::kEnterPreOperational;
  else if (c == "reset") cmd = canopen::NmtCommand::kResetNode;
  else if (c == "reset-comm") cmd = canopen::NmtCommand::kResetCommunication;
  else throw std::invalid_argument("nmt command '" + c + "': expected start, stop, preop, reset or reset-comm");
  if (!r.contains("node")) throw std::invalid_argument("nmt needs \"node\": 1..127 or \"all\"");
  const unsigned node = r["node"] == "all" ? 0U : static_cast<unsigned>(parse_unsigned(r["node"], "node", 127));
  if (auto ec = send_nmt(cmd, node)) throw std::runtime_error(ec.message());
  return {{"ok", true}};
}

Daemon::Json Daemon::cmd_sdo(ClientId client, const Json& r, bool upload, bool& deferred) {
  if (!r.contains("node") || !r.contains("index")) throw std::invalid_argument("sdo needs \"node\", \"index\", \"sub\" and \"type\"");
  const auto node = static_cast<canopen::NodeId>(parse_unsigned(r["node"], "node", 127));
  if (!worker_->has_node(node)) throw std::invalid_argument("node " + std::to_string(node) + " is not an axis of this configuration");
  SdoJob j{client, r.contains("id") ? r["id"] : Json(), upload,
           static_cast<std::uint16_t>(parse_unsigned(r["index"], "index", 0xFFFF)),
           static_cast<std::uint8_t>(r.contains("sub") ? parse_unsigned(r["sub"], "sub", 0xFF) : 0), canopen::DataType::kDomain, {},
           false};
  const std::string type = r.value("type", upload ? "domain" : "");
  const auto t = canopen::parse_type_name(type);
  if (!t) throw std::invalid_argument("type '" + type + "': expected u8 u16 u32 u64 i8 i16 i32 i64 f32 f64 string domain");
  j.type = *t;
  if (!upload) {
    if (!r.contains("value")) throw std::invalid_argument("sdo-write needs \"value\" (domain: hex)");
    const Json& v = r["value"];
    const std::string text = v.is_string() ? v.get<std::string>() : v.dump();
    j.data = j.type == canopen::DataType::kDomain ? from_hex(text) : canopen::encode_value(j.type, text);
  }
  sdo_jobs_[node].push_back(std::move(j));
  deferred = true;
  run_sdo_jobs();
  return {};
}

void Daemon::run_sdo_jobs() {
  const auto now = Clock::now();
  for (auto& [node, jobs] : sdo_jobs_) {
    if (reconfiguring(node)) continue;  // its SDO server is busy with the setup
    canopen::SdoClient* c = worker_->sdo(node);
    while (c != nullptr && !jobs.empty() && !c->busy()) {
      SdoJob& j = jobs.front();
      if (j.started) {
        if (const std::error_code ec = c->result()) {
          char code[16];
          std::snprintf(code, sizeof code, "0x%08X", static_cast<unsigned>(ec.value()));
          reply(j.client, j.id, {{"ok", false}, {"error", std::string("SDO abort ") + code + ": " + ec.message()},
                                 {"abort_code", code}, {"by_server", c->aborted_by_server()}});
        } else if (j.upload) {
          Json body = {{"ok", true}, {"hex", to_hex(c->data())}};
          try {
            body["value"] = j.type == canopen::DataType::kDomain ? to_hex(c->data()) : canopen::format_value(j.type, c->data());
          } catch (const std::exception& e) {
            body = {{"ok", false}, {"error", e.what()}, {"hex", to_hex(c->data())}};
          }
          reply(j.client, j.id, std::move(body));
        } else {
          reply(j.client, j.id, {{"ok", true}});
        }
        jobs.pop_front();
        continue;
      }
      const std::error_code ec = j.upload ? c->start_upload(j.index, j.sub, now) : c->start_download(j.index, j.sub, j.data, now);
      if (ec) {
        reply(j.client, j.id, {{"ok", false}, {"error", ec.message()}});
        jobs.pop_front();
        continue;
      }
      j.started = true;
    }
  }
}

bool Daemon::reconfiguring(canopen::NodeId node) const {
  for (const auto& [axis, r] : reconfigure_) {
    if (r.job && config_.axes[axis].node == node) return true;
  }
  return false;
}

void Daemon::send_watch_updates() {
  const auto now = Clock::now();
  if (watchers_.empty() || now < next_watch_) return;
  std::chrono::milliseconds shortest{60000};
  for (const auto& [c, w] : watchers_) shortest = std::min(shortest, w.second);
  next_watch_ = now + shortest;
  Json s = status_json();
  s.erase("ok");
  s["event"] = "status";
  broadcast(s);
}

Daemon::Json Daemon::status_json() {
  const Status& s = cycle_->status();
  Json axes = Json::array();
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisStatus& a = s.axes[i];
    const config::AxisConfig& c = config_.axes[i];
    axes.push_back({{"axis", c.name}, {"node_id", c.node}, {"mode", mode_name(c.mode)}, {"state", std::string(drives::to_string(a.state))},
                    {"statusword", hex4(a.statusword)}, {"enable", enable_name(a.enable)},
                    {"nmt", a.nmt_heard ? std::string(canopen::to_string(static_cast<canopen::NmtState>(a.nmt_state))) : "unknown"},
                    {"lost", a.lost}, {"position_unverified", a.position_unverified}, {"phase", std::string(to_string(a.phase))}, {"move", a.move_id}, {"position_rad", a.position_rad},
                    {"velocity_rad_s", a.velocity_rad_s}, {"current_a", std::isfinite(a.current_a) ? Json(a.current_a) : Json()},
                    {"reference_rad", a.reference_rad}, {"last_error_code", hex4(a.last_error_code)}, {"copper_j", a.copper_j},
                    {"electrical_j", a.electrical_j}});
  }
  // Percentiles of the wake-up latency, each the upper edge of its bin (1 µs wide to 200 µs).
  const LatencyHistogram& h = s.stats.latency;
  auto us = [](std::int64_t ns) { return static_cast<double>(ns) / 1000.0; };
  Json bins = Json::array();  // [upper edge µs, count] of the bins that are not empty
  for (std::size_t b = 0; b < h.counts.size(); ++b) {
    if (h.counts[b] != 0) bins.push_back({b + 1 < h.counts.size() ? us(LatencyHistogram::upper_ns(b)) : -1.0, h.counts[b]});
  }
  const Json latency = {{"p50_us", us(h.quantile_ns(0.5))}, {"p99_us", us(h.quantile_ns(0.99))},
                        {"p999_us", us(h.quantile_ns(0.999))}, {"max_us", us(s.stats.worst_latency_ns)},
                        {"samples", h.total}, {"histogram", bins}};
  Json sync = {{"source", std::string(to_string(s.sync_source))}, {"counter", config_.bus.sync_counter}};
  if (s.sync_source == SyncSource::kKernel) {
    sync["heard"] = s.stats.own_syncs;
    sync["interval_us"] = s.stats.sync_interval_us;
    sync["phase_us"] = us(s.stats.sync_phase_ns);
    sync["worst_phase_us"] = us(s.stats.sync_worst_phase_ns);
    sync["timer_latency_us"] = us(s.stats.sync_latency_estimate_ns);
    sync["cycle_offset_us"] = us(config::cycle_phase(config_).count());
  }
  return {{"ok", true},
          {"interface", config_.bus.interface},
          {"bus", std::string(to_string(s.bus))},
          {"period_ms", std::chrono::duration<double, std::milli>(cycle_->period()).count()},
          {"realtime", rt_ && rt_->realtime()},
          {"stopping", stopping_},
          {"cycle", s.cycle},
          {"bus_load", config_.bus_load},
          {"sync", sync},
          {"moves_log", {{"held_lines", moves_log_.held()}, {"dropped_lines", moves_log_.dropped()}}},
          {"stats", {{"cycles", s.stats.cycles}, {"overruns", s.stats.overruns}, {"worst_latency_us", static_cast<double>(s.stats.worst_latency_ns) / 1000.0},
                     {"last_latency_us", static_cast<double>(s.stats.last_latency_ns) / 1000.0}, {"worst_work_us", static_cast<double>(s.stats.worst_work_ns) / 1000.0},
                     {"latency", latency}, {"late_cycles", s.stats.late_cycles}, {"skipped_periods", s.stats.skipped_periods},
                     {"event_queue_full", s.stats.event_queue_full},
                     {"trace_dropped", s.stats.trace_dropped}, {"send_errors", s.stats.send_errors},
                     {"tx_failed", s.bus_stats.tx_failed}, {"rx_dropped", s.bus_stats.rx_dropped},
                     {"bus_off", s.bus_stats.bus_off}, {"error_passive", s.bus_stats.error_passive}}},
          {"axes", axes}};
}

}  // namespace joule::daemon
