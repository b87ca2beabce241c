// SPDX-License-Identifier: Apache-2.0
#include "joule/daemon/simulation.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace joule::daemon {
namespace {

std::vector<std::string> module_candidates() {
  std::vector<std::string> out;
  if (const char* env = std::getenv("JOULE_SIM_MODULE"); env != nullptr && *env != '\0') out.emplace_back(env);
#ifdef JOULE_SIM_MODULE_BESIDE
  // In the build tree: relative to the running executable's directory.
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const std::filesystem::path beside = exe.parent_path() / JOULE_SIM_MODULE_BESIDE;
    if (std::filesystem::exists(beside, ec)) out.emplace_back(beside.lexically_normal().string());
  }
#endif
#ifdef JOULE_SIM_MODULE_INSTALLED
  out.emplace_back(JOULE_SIM_MODULE_INSTALLED);
#endif
  return out;
}

}  // namespace

std::string simulated_drives(const config::Config& config, std::size_t bus) {
  std::ostringstream y;
  y.precision(17);
  // The machine's DC buses are the drives' shared supplies (one per name in jouled's process,
  // shared by its simulated buses), their truth in 0x2006.
  if (!config.dc_buses.empty()) {
    y << "dc_links:\n";
    for (const config::DcBusConfig& d : config.dc_buses) {
      y << "  - {name: \"" << d.name << "\", brake_resistor: " << (d.brake_resistor ? "true" : "false")
        << ", regen_efficiency: " << d.regen_efficiency << ", motoring_efficiency: " << d.motoring_efficiency << "}\n";
    }
  }
  y << "drives:\n";
  for (const config::AxisConfig& a : config.axes) {
    if (a.bus != bus) continue;
    const profiles::Motor& m = a.motor.model;
    const double rated = a.motor.rated_current_a > 0 ? a.motor.rated_current_a : 3.0;
    const double limit =
        std::isfinite(a.limits.current_a) && a.limits.current_a < 1e6 ? a.limits.current_a : 3.0 * rated;
    y << "  - node: " << a.node << "\n    name: " << a.name << "\n    encoder: " << a.encoder_increments
      << "\n    rated_current: " << rated << "\n    heartbeat_ms: 0\n    motor: {inertia: " << m.inertia_kg_m2
      << ", resistance: " << m.resistance_ohm << ", torque_constant: " << m.torque_constant_nm_a
      << ", viscous: " << m.viscous_nm_s_rad << ", coulomb: " << m.constant_torque_nm << ", current_limit: " << limit
      << "}\n";
    // The simulated drive is the one the axis's EDS describes: its objects, modes and fixed PDOs.
    if (!a.eds.empty()) y << "    eds: \"" << a.eds << "\"\n";
    if (a.dc_bus != config::kNoDcBus) y << "    dc_link: \"" << config.dc_buses[a.dc_bus].name << "\"\n";
  }
  return y.str();
}

Simulation::Simulation(const config::Config& config, std::size_t bus)
    : network_([] {
        return canopen::Timestamp{
            std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())};
      }) {
  std::string tried;
  for (const std::string& path : module_candidates()) {
    if (!std::filesystem::exists(path)) {
      tried += (tried.empty() ? "" : ", ") + path;
      continue;
    }
    module_ = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (module_ == nullptr)
      throw std::runtime_error("bus.interface is sim, but the simulation module " + path +
                               " cannot be loaded: " + ::dlerror());
    path_ = path;
    break;
  }
  if (module_ == nullptr) {
    throw std::runtime_error(
        "bus.interface is sim, but the simulation module (joule-sim.so, built with joule-vdrive) is not installed; "
        "tried " +
        (tried.empty() ? std::string("nothing") : tried) + " (set JOULE_SIM_MODULE to its path)");
  }
  auto* create = reinterpret_cast<canopen::CreateSimulation*>(::dlsym(module_, canopen::kCreateSimulationSymbol));
  if (create == nullptr) {
    ::dlclose(module_);
    throw std::runtime_error(path_ + " is not a joule simulation module: no " + canopen::kCreateSimulationSymbol);
  }
  std::string error;
  nodes_.reset(create(network_, simulated_drives(config, bus), error));
  if (!nodes_) {
    ::dlclose(module_);
    throw std::runtime_error("the simulated drives did not start: " + error);
  }
}

Simulation::~Simulation() {
  nodes_.reset();
  if (module_ != nullptr) ::dlclose(module_);
}

std::unique_ptr<canopen::Bus> Simulation::connect(const std::string& name) { return network_.connect(name); }

std::string Simulation::describe() const { return nodes_->describe() + " (" + path_ + ")"; }

}  // namespace joule::daemon
