# SPDX-License-Identifier: Apache-2.0
# daemon/: joule::daemon (the real-time cycle, move planning, the energy log, the control
# protocol, systemd notification), and on it the executables jouled and joulectl.
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
find_package(Threads REQUIRED)

add_library(joule_daemon
  src/cycle.cpp src/cycle_messages.cpp src/axis_controller.cpp src/axis_feedback.cpp src/axis_homing.cpp
  src/bus_supervisor.cpp
  src/machine.cpp
  src/supply_meter.cpp
  src/supply_log.cpp
  src/energy_meter.cpp
  src/rt_thread.cpp
  src/sync_steering.cpp
  src/planner.cpp
  src/logs.cpp
  src/control_server.cpp
  src/notify.cpp src/service_status.cpp src/trace_writer.cpp src/lifecycle.cpp
  src/simulation.cpp
  src/control_protocol.cpp
  src/sdo_jobs.cpp
  src/move_log.cpp
  src/metrics.cpp
  src/journal.cpp
  src/startup.cpp src/axis_setup.cpp
  src/daemon.cpp
  src/daemon_control.cpp
  src/jouled_log.cpp src/preflight.cpp src/records.cpp src/sdo_router.cpp src/sdo_port.cpp src/brakes.cpp src/homing_coordinator.cpp src/move_tracker.cpp src/identification.cpp
  src/identify_files.cpp src/axis_waiters.cpp src/event_reporter.cpp
  src/reconfigurer.cpp src/watchers.cpp
  src/control_service.cpp)
add_library(joule::daemon ALIAS joule_daemon)
target_include_directories(joule_daemon PUBLIC include)
target_link_libraries(joule_daemon PUBLIC joule::drives joule::profiles joule::canopen joule::config
  nlohmann_json::nlohmann_json Threads::Threads PRIVATE joule::plot PkgConfig::SYSTEMD joule::warnings)

# Where bus.interface: sim finds the simulation module: a path, not a link (jouled links no
# emulator code); building jouled builds the module too. In the build tree it lies at the same
# place relative to every executable there (build/daemon/jouled, build/tests/...), so the
# binaries carry no build path; installed, in libdir/joule.
file(RELATIVE_PATH _joule_sim_relative ${CMAKE_CURRENT_BINARY_DIR} ${PROJECT_BINARY_DIR}/vdrive/joule-sim.so)
target_compile_definitions(joule_daemon PRIVATE
  JOULE_SIM_MODULE_BESIDE="${_joule_sim_relative}"
  JOULE_SIM_MODULE_INSTALLED="${CMAKE_INSTALL_FULL_LIBDIR}/joule/joule-sim.so")

add_executable(jouled jouled/main.cpp)
add_dependencies(jouled joule-sim)
target_link_libraries(jouled PRIVATE joule::daemon joule::cli joule::warnings)
install(TARGETS jouled RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})

add_executable(joulectl joulectl/main.cpp joulectl/direct.cpp joulectl/client.cpp)
target_link_libraries(joulectl PRIVATE joule::canopen joule::drives joule::cli nlohmann_json::nlohmann_json joule::warnings)
install(TARGETS joulectl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
