// SPDX-License-Identifier: Apache-2.0
// jouled: the joule daemon. Reads the YAML configuration, brings the drives up and runs the
// real-time cycle until SIGTERM. `--check` validates a configuration without touching the bus
// (exit 2 when it is not valid) and what start-up needs from this machine (exit 1 when it lacks it).

#include <CLI/CLI.hpp>

#include <cstdio>

#include "joule/cli/cli.hpp"
#include "joule/config/config.hpp"
#include "joule/daemon/daemon.hpp"
#include "joule/daemon/preflight.hpp"

int main(int argc, char** argv) {
  CLI::App app{"jouled: CAN-bus drive controller daemon with energy-optimal motion profiles"};
  std::string path = "/etc/joule/joule.yaml";
  bool check = false;
  app.add_option("--config,-c", path, "the YAML configuration")->capture_default_str();
  app.add_flag("--check", check, "check the configuration (and the bus load it implies) and exit");
  joule::cli::add_version(app, "jouled");
  if (const auto status = joule::cli::parse(app, argc, argv, "jouled")) return *status;

  joule::config::Config config;
  try {
    config = joule::config::load(path);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "jouled: %s\n", e.what());
    return 2;
  }
  if (check) {
    for (const auto& w : config.warnings) std::fprintf(stderr, "jouled: warning: %s\n", w.c_str());
    // One line per bus: its axes, SYNC and load.
    for (std::size_t b = 0; b < config.buses.size(); ++b) {
      const auto& bus = config.buses[b];
      const std::string named =
          bus.name == bus.interface ? bus.interface : "bus '" + bus.name + "' (" + bus.interface + ")";
      std::printf("%s: %zu axes on %s, SYNC every %.3g ms, bus load %.1f %% (at most %zu such axes at %u bit/s)\n",
                  path.c_str(), config.axes_on(b).size(), named.c_str(),
                  static_cast<double>(bus.sync_period.count()) / 1000.0, bus.load * 100.0,
                  joule::config::max_axes(config, b), bus.bitrate);
    }
    for (const auto& a : config.axes) {
      if (a.eds_features.empty()) continue;
      std::printf("axis '%s' (node %u on %s, %s):\n", a.name.c_str(), a.node, config.bus_of(a).name.c_str(),
                  a.eds.c_str());
      for (const auto& f : a.eds_features) std::printf("  %s\n", f.c_str());
    }
    // The configuration is valid; what start-up needs from this machine, each problem named.
    const std::vector<std::string> problems = joule::daemon::startup_problems(config);
    for (const auto& p : problems) std::fprintf(stderr, "jouled: cannot start here: %s\n", p.c_str());
    return problems.empty() ? 0 : 1;
  }
  try {
    joule::daemon::Daemon daemon(std::move(config));
    return daemon.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "jouled: error: %s\n", e.what());
    return 1;
  }
}
