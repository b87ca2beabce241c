// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/startup.hpp"

// jouled's start-up: the buses, another master, the boot-up of every node, the drives' setup
// over SDO, the cycle and its SYNC, enabling.

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <set>
#include <stdexcept>
#include <string>
#include <system_error>

#include "joule/canopen/emcy.hpp"
#include "joule/canopen/hex.hpp"
#include "joule/canopen/nmt.hpp"
#include "joule/canopen/socketcan_bus.hpp"
#include "joule/daemon/axis_waiters.hpp"

namespace joule::daemon {
namespace {
// Four seconds of a 1 Mbit/s bus at full load (about 8 000 frames a second, a kilobyte each in
// the kernel's accounting).
constexpr int kReceiveBufferBytes = 32 << 20;

// What the kernel granted the cycle's socket (it reports twice the bytes set: its bookkeeping).
void check_receive_buffer(const canopen::Bus& bus, const std::string& interface, JouledLog& log) {
  int granted = 0;
  socklen_t size = sizeof granted;
  if (bus.native_handle() < 0 || ::getsockopt(bus.native_handle(), SOL_SOCKET, SO_RCVBUF, &granted, &size) != 0) return;
  if (granted >= kReceiveBufferBytes) return;
  log.log(Priority::kWarning,
          interface + ": the receive buffer is " + std::to_string(granted / 2048) + " KiB, not the " +
              std::to_string(kReceiveBufferBytes >> 20) +
              " MiB jouled asks for: a cycle held up for longer than the frames it holds loses samples (net.core."
              "rmem_max; the package's /usr/lib/sysctl.d/60-joule.conf raises it: sysctl --system)");
}
}  // namespace

Startup::Startup(const config::Config& config, JouledLog& log, Notifier& notify, Plant& plant, BusPort& nmt,
                 std::function<void()> on_machine)
    : config_(config), log_(log), notify_(notify), plant_(plant), nmt_(nmt), on_machine_(std::move(on_machine)) {}

void Startup::run() {
  open_buses();
  notify_.status("listening for another master");
  listen_for_other_masters();
  notify_.status("waiting for boot-up");
  wait_for_boot();
  plant_.drives.resize(config_.axes.size());
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const config::AxisConfig& a = config_.axes[i];
    apply_setup(config_, log_, plant_, i, setup_axis(*plant_.buses[a.bus].worker_bus, a, config_.buses[a.bus]));
  }
  start_cycle();
  enable_all();
}

void Startup::open_buses() {
  plant_.buses.resize(config_.buses.size());
  for (std::size_t b = 0; b < config_.buses.size(); ++b) {
    const config::BusConfig& bc = config_.buses[b];
    BusLink& link = plant_.buses[b];
    notify_.status("opening " + bc.interface);
    if (bc.simulated()) {
      notify_.status("starting the simulated drives");
      link.simulation = std::make_unique<Simulation>(config_, b);
      log_.log(Priority::kNotice, "bus '" + bc.name + "' is simulated: " + link.simulation->describe());
    }
    link.worker_bus = open_bus(config_, plant_, b, false);
    link.rt = open_bus(config_, plant_, b, true);
    if (!bc.simulated()) check_receive_buffer(*link.rt, bc.interface, log_);
    if (config_.log.trace_candump) link.trace = open_bus(config_, plant_, b, false);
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
void Startup::listen_for_other_masters() {
  std::chrono::milliseconds listen{300};
  for (const auto& bc : config_.buses)
    listen = std::max(listen, std::chrono::duration_cast<std::chrono::milliseconds>(3 * bc.sync_period));
  const auto deadline = Clock::now() + listen;
  while (Clock::now() < deadline) {
    for (std::size_t b = 0; b < plant_.buses.size(); ++b) {
      const config::BusConfig& bc = config_.buses[b];
      canopen::Bus& bus = *plant_.buses[b].worker_bus;
      const unsigned own_heartbeat = canopen::cob::heartbeat(static_cast<canopen::NodeId>(bc.master_node_id));
      std::error_code ec;
      if (!bus.wait(std::chrono::milliseconds{10 / static_cast<int>(plant_.buses.size()) + 1}, ec)) continue;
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
void Startup::wait_for_boot() {
  const std::size_t n = plant_.buses.size();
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
        if (auto ec = plant_.buses[b].worker_bus->send(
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
        if (!plant_.buses[b].worker_bus->wait(std::chrono::milliseconds{20 / static_cast<int>(n) + 1}, ec)) continue;
        canopen::ReceivedFrame r;
        for (int i = 0; i < 10000 && plant_.buses[b].worker_bus->receive(r, ec); ++i) {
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

void Startup::start_cycle() {
  std::vector<std::unique_ptr<Cycle>> cycles;
  std::vector<std::vector<std::size_t>> axes;
  RealtimeOptions rto;
  rto.priority = config_.realtime.priority;
  rto.cpu = config_.realtime.cpu;
  for (std::size_t b = 0; b < plant_.buses.size(); ++b) {
    const config::BusConfig& bc = config_.buses[b];
    BusLink& link = plant_.buses[b];
    CycleSetup setup;
    setup.period = bc.sync_period;
    setup.master_node = static_cast<canopen::NodeId>(bc.master_node_id);
    setup.master_heartbeat = bc.master_heartbeat;
    axes.push_back(config_.axes_on(b));
    for (std::size_t i : axes.back())
      setup.axes.push_back(axis_setup(config_.axes[i], plant_.drives[i].units, plant_.drives[i].current_feedback,
                                      plant_.drives[i].quick_stop));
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
  plant_.machine = std::make_unique<Machine>(std::move(cycles), axes, config_.stop_all_on_fault);
  std::vector<Machine::SupplySetup> supplies;
  for (const config::DcBusConfig& d : config_.dc_buses)
    supplies.push_back({d.axes, d.regen_efficiency, d.motoring_efficiency, d.brake_resistor});
  plant_.machine->set_supplies(supplies);
  on_machine_();
  plant_.machine->assume_booted(Clock::now());  // a node silent from now on is lost after its timeout
  for (const auto& a : config_.axes) (void)nmt_.send_nmt(a.bus, canopen::NmtCommand::kStart, a.node);

  for (std::size_t b = 0; b < plant_.buses.size(); ++b) {
    BusLink& link = plant_.buses[b];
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
  plant_.rt = std::make_unique<RealtimeThread>(*plant_.machine, rto);
  for (const auto& w : plant_.rt->warnings()) log_.log(Priority::kWarning, w);
}

void Startup::enable_all() {
  Command c;
  c.type = Command::Type::kEnable;
  c.axes = static_cast<AxisMask>((AxisMask{1} << config_.axes.size()) - 1);
  for (int tries = 0; !plant_.machine->submit(c); ++tries) {  // the cycle runs meanwhile: it empties the queue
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
    while (plant_.machine->next_event(e)) {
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

std::unique_ptr<canopen::Bus> open_bus(const config::Config& config, const Plant& plant, std::size_t bus,
                                       bool realtime) {
  if (plant.buses[bus].simulation) return plant.buses[bus].simulation->connect(realtime ? "jouled-rt" : "jouled");
  canopen::SocketCanOptions options;
  // The cycle never waits: a full transmit queue fails its send at once (counted), no retry pause.
  if (realtime) options.tx_retry.max_retries = 0;
  // A cycle that was held up (a loaded host) finds every frame that came meanwhile: the kernel's
  // default (about 200 kB, a few hundred frames) is a fraction of a second of a busy bus, and the
  // samples it drops are gaps no drive made. Above net.core.rmem_max it needs CAP_NET_ADMIN.
  options.receive_buffer_bytes = kReceiveBufferBytes;
  try {
    return std::make_unique<canopen::SocketCanBus>(config.buses[bus].interface, options);
  } catch (const std::system_error& e) {
    if (e.code() != std::errc::address_family_not_supported) throw;
    throw std::runtime_error(std::string(e.what()) +
                             "; to try jouled without CAN, run it on simulated drives: bus.interface: sim "
                             "(config/sim.yaml is the example robot)");
  }
}

void apply_setup(const config::Config& config, JouledLog& log, Plant& plant, std::size_t i, const Configured& c) {
  const config::AxisConfig& a = config.axes[i];
  for (const auto& [priority, message] : c.notes) log.log(priority, message, log.axis_fields(i));
  plant.drives[i] = c;
  plant.drives[i].notes.clear();  // logged
  log.log(Priority::kInfo,
          "axis '" + a.name + "' (node " + std::to_string(a.node) + ", " + std::string(drives::to_string(a.mode)) +
              "): configured",
          log.axis_fields(i));
}

}  // namespace joule::daemon
