# SPDX-License-Identifier: Apache-2.0
# Two kinds of tests, told apart by ctest label:
#   unit  - in-process, on LoopbackBus and pure functions; one ctest entry per GoogleTest case;
#   vcan  - on real SocketCAN; each binary runs under tests/harness/vcan-run, natively where the
#           kernel has vcan, else inside user-mode-linux (one boot per binary).
find_package(GTest REQUIRED)
include(GoogleTest)

set(JOULE_VCAN_RUN ${CMAKE_CURRENT_SOURCE_DIR}/harness/vcan-run)

add_library(joule_test_support STATIC support/subprocess.cpp)
target_include_directories(joule_test_support PUBLIC support)
target_link_libraries(joule_test_support PRIVATE joule::warnings)

# joule_unit_test(NAME SOURCES... LIBS ...)
function(joule_unit_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main GTest::gmock joule::warnings)
  gtest_discover_tests(${name} PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endfunction()

# joule_vcan_test(NAME SOURCES... LIBS ...): one ctest entry for the whole binary.
function(joule_vcan_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} joule_test_support GTest::gtest_main joule::warnings)
  add_test(NAME vcan.${name} COMMAND ${JOULE_VCAN_RUN} $<TARGET_FILE:${name}> --gtest_color=no)
  # Natively the tests share vcan0/vcan1, so they take turns.
  set_tests_properties(vcan.${name} PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 TIMEOUT 900
    RESOURCE_LOCK vcan)
endfunction()

joule_unit_test(canopen_unit_tests
  SOURCES
    unit/canopen/frame_test.cpp
    unit/canopen/candump_log_test.cpp
    unit/canopen/loopback_bus_test.cpp
    unit/canopen/bus_error_test.cpp
    unit/canopen/tx_retry_test.cpp
    unit/canopen/sdo_client_test.cpp
    unit/canopen/nmt_test.cpp
    unit/canopen/pdo_test.cpp
    unit/canopen/eds_test.cpp
    unit/canopen/data_type_test.cpp
    unit/canopen/trace_test.cpp
    unit/canopen/master_test.cpp
  LIBS joule::canopen)
target_compile_definitions(canopen_unit_tests PRIVATE JOULE_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")

joule_unit_test(canopen_slave_unit_tests
  SOURCES
    unit/canopen_slave/sdo_server_test.cpp
    unit/canopen_slave/slave_test.cpp
    unit/canopen_slave/pdo_slave_test.cpp
  LIBS joule::canopen_slave)
target_compile_definitions(canopen_slave_unit_tests PRIVATE JOULE_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")

joule_vcan_test(socketcan_vcan_tests
  SOURCES vcan/socketcan_test.cpp
  LIBS joule::canopen)

joule_unit_test(profiles_unit_tests
  SOURCES
    unit/profiles/profile_test.cpp
    unit/profiles/paper_values_test.cpp
    unit/profiles/plan_test.cpp
    unit/profiles/stop_ramp_test.cpp
    unit/profiles/plan_property_test.cpp
    unit/profiles/allocation_counter.cpp
    unit/profiles/energy_test.cpp
    unit/profiles/identify_test.cpp
    unit/profiles/friction_optimum_test.cpp
    unit/profiles/from_state_test.cpp
    unit/profiles/waypoints_test.cpp
    unit/profiles/battery_test.cpp
    unit/profiles/battery_grid_test.cpp
  LIBS joule::profiles)
target_include_directories(profiles_unit_tests PRIVATE support)
find_package(Eigen3 REQUIRED NO_MODULE)
target_link_libraries(profiles_unit_tests PRIVATE Eigen3::Eigen)

find_package(nlohmann_json REQUIRED)
joule_unit_test(tools_unit_tests
  SOURCES tools/joule_profile_cli_test.cpp
  LIBS joule_test_support nlohmann_json::nlohmann_json)
target_compile_definitions(tools_unit_tests PRIVATE JOULE_PROFILE_EXE="$<TARGET_FILE:joule-profile>")
add_dependencies(tools_unit_tests joule-profile)

joule_unit_test(drives_unit_tests
  SOURCES unit/drives/cia402_test.cpp unit/drives/units_test.cpp unit/drives/setup_test.cpp
          unit/drives/cyclic_drive_test.cpp unit/drives/feedback_trust_test.cpp
  LIBS joule::drives joule::profiles)

joule_unit_test(vdrive_unit_tests
  SOURCES unit/vdrive/cia402_slave_test.cpp unit/vdrive/motor_model_test.cpp unit/vdrive/servo_loop_test.cpp
          unit/vdrive/vdrive_test.cpp unit/vdrive/homing_test.cpp unit/vdrive/profile_modes_test.cpp
          unit/vdrive/dc_link_test.cpp
  LIBS joule::vdrive joule::drives joule::profiles)
target_compile_definitions(vdrive_unit_tests PRIVATE JOULE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(drives_unit_tests PRIVATE support)
target_include_directories(vdrive_unit_tests PRIVATE support)

joule_vcan_test(joulectl_vcan_tests
  SOURCES vcan/joulectl_test.cpp
  LIBS joule::canopen)
target_compile_definitions(joulectl_vcan_tests PRIVATE JOULECTL_EXE="$<TARGET_FILE:joulectl>")
add_dependencies(joulectl_vcan_tests joulectl)

joule_vcan_test(vdrive_vcan_tests
  SOURCES vcan/vdrive_test.cpp
  LIBS joule::drives joule::canopen)
target_compile_definitions(vdrive_vcan_tests PRIVATE JOULE_VDRIVE_EXE="$<TARGET_FILE:joule-vdrive>" JOULECTL_EXE="$<TARGET_FILE:joulectl>")
add_dependencies(vdrive_vcan_tests joule-vdrive joulectl)

# An independent client: Debian's python3-can driving joule-vdrive by raw frames.
add_test(NAME vcan.vdrive_python_can_client
  COMMAND ${JOULE_VCAN_RUN} ${CMAKE_CURRENT_SOURCE_DIR}/vcan/python_can_client.sh $<TARGET_FILE:joule-vdrive>)
set_tests_properties(vcan.vdrive_python_can_client PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 TIMEOUT 900
  RESOURCE_LOCK vcan)

joule_unit_test(config_unit_tests
  SOURCES unit/config/config_test.cpp unit/config/bus_timing_test.cpp
  LIBS joule::config)
target_include_directories(config_unit_tests PRIVATE support)
target_compile_definitions(config_unit_tests PRIVATE JOULE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

joule_unit_test(daemon_unit_tests
  SOURCES unit/daemon/cycle_test.cpp unit/daemon/cycle_homing_test.cpp unit/daemon/energy_meter_test.cpp unit/daemon/energy_truth_test.cpp unit/daemon/battery_truth_test.cpp
          unit/daemon/feedback_fuzz_test.cpp unit/daemon/cycle_feedback_test.cpp unit/daemon/cycle_retarget_test.cpp unit/daemon/planner_test.cpp unit/daemon/log_limiter_test.cpp
          unit/daemon/log_file_test.cpp unit/daemon/control_protocol_test.cpp unit/daemon/queues_test.cpp
          unit/daemon/line_framer_test.cpp unit/daemon/sdo_jobs_test.cpp unit/daemon/move_log_test.cpp
          unit/daemon/notify_test.cpp unit/daemon/sync_steering_test.cpp unit/daemon/metrics_test.cpp
          unit/daemon/machine_test.cpp unit/daemon/supply_test.cpp unit/daemon/brakes_test.cpp unit/daemon/homing_test.cpp unit/daemon/move_tracker_test.cpp unit/daemon/identification_test.cpp unit/daemon/axis_waiters_test.cpp unit/daemon/event_reporter_test.cpp unit/daemon/reconfigurer_test.cpp unit/daemon/watchers_test.cpp unit/daemon/control_service_test.cpp unit/daemon/axis_controller_test.cpp unit/daemon/cycle_profile_position_test.cpp unit/daemon/trace_writer_test.cpp unit/daemon/lifecycle_test.cpp unit/daemon/sdo_router_test.cpp unit/daemon/records_test.cpp unit/daemon/preflight_test.cpp
  LIBS joule::daemon joule::vdrive)
target_include_directories(daemon_unit_tests PRIVATE support)
target_compile_definitions(daemon_unit_tests PRIVATE JOULE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

joule_vcan_test(jouled_vcan_tests
  SOURCES vcan/jouled_test.cpp vcan/jouled_faults_test.cpp vcan/jouled_axes_test.cpp
  LIBS nlohmann_json::nlohmann_json)
target_include_directories(jouled_vcan_tests PRIVATE support)
target_compile_definitions(jouled_vcan_tests PRIVATE JOULE_SOURCE_DIR="${PROJECT_SOURCE_DIR}" JOULE_VDRIVE_EXE="$<TARGET_FILE:joule-vdrive>" JOULED_EXE="$<TARGET_FILE:jouled>"
  JOULECTL_EXE="$<TARGET_FILE:joulectl>")
add_dependencies(jouled_vcan_tests joule-vdrive jouled joulectl)

# jouled natively on the simulated bus: a unit test, no CAN needed.
joule_unit_test(jouled_sim_tests
  SOURCES unit/daemon/jouled_sim_test.cpp
  LIBS joule_test_support nlohmann_json::nlohmann_json)
target_include_directories(jouled_sim_tests PRIVATE support)
target_compile_definitions(jouled_sim_tests PRIVATE JOULED_EXE="$<TARGET_FILE:jouled>"
  JOULECTL_EXE="$<TARGET_FILE:joulectl>" JOULE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(jouled_sim_tests jouled joulectl)

# The Python client (python/joule) against jouled on the simulated bus.
add_test(NAME unit.python_client
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/test_client.py)
set_tests_properties(unit.python_client PROPERTIES LABELS unit TIMEOUT 300
  ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/python;JOULED=$<TARGET_FILE:jouled>;PYTHONDONTWRITEBYTECODE=1")

# Every plot joule writes, rendered by rsvg-convert and read back as pixels.
add_test(NAME unit.plots_render
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/plots/test_plots.py $<TARGET_FILE:joule-profile>
          $<TARGET_FILE:jouled> ${PROJECT_SOURCE_DIR})
set_tests_properties(unit.plots_render PROPERTIES LABELS unit TIMEOUT 600 ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1")

# The man pages built from man/*.md and the README.
add_test(NAME unit.man_pages COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/man/check_pages.sh ${JOULE_MAN_DIR}
  ${PROJECT_SOURCE_DIR}/README.md)
set_tests_properties(unit.man_pages PROPERTIES LABELS unit)

# The Debian package: scripts/package builds it (its own release tree, build-package/), then it is
# linted, installed into a throw-away root, checked and purged. Label `package`: scripts/test runs
# it after the rest, in CI or with JOULE_PACKAGE=1.
add_test(NAME package.debian COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package/check_deb.sh --build ${PROJECT_SOURCE_DIR})
set_tests_properties(package.debian PROPERTIES LABELS package TIMEOUT 1800)

# The systemd unit: verify prints nothing; the offline security exposure stays low (1.6 today).
# The shipped configuration, a two-bus robot (a base on can0, an arm's vertical lift with brake and
# homing on can1), is what `jouled --check` accepts, bus by bus.
add_test(NAME unit.shipped_config_checks COMMAND $<TARGET_FILE:jouled> --check --config ${PROJECT_SOURCE_DIR}/config/joule.yaml)
set_tests_properties(unit.shipped_config_checks PROPERTIES LABELS unit
  PASS_REGULAR_EXPRESSION "joule.yaml: 2 axes on bus 'base' .can0., SYNC every 5 ms.*joule.yaml: 1 axes on bus 'arm' .can1., SYNC every 5 ms"
  FAIL_REGULAR_EXPRESSION "warning|error")

add_test(NAME unit.systemd_unit COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/systemd/check_unit.sh
  ${PROJECT_SOURCE_DIR}/systemd/jouled.service $<TARGET_FILE:jouled> 2.0)
set_tests_properties(unit.systemd_unit PROPERTIES LABELS unit)

# jouled and joulectl hold no emulator code (the configure also checks their link closure:
# cmake/JouleLinkCheck.cmake). The emulator's own binary must hold it, or the check means nothing.
add_test(NAME architecture.production_holds_no_emulator_code
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/architecture/no_emulator_symbols.sh
          $<TARGET_FILE:jouled> $<TARGET_FILE:joulectl>)
add_test(NAME architecture.the_symbol_check_finds_the_emulator
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/architecture/no_emulator_symbols.sh $<TARGET_FILE:joule-vdrive>)
set_tests_properties(architecture.the_symbol_check_finds_the_emulator PROPERTIES WILL_FAIL TRUE)
set_tests_properties(architecture.production_holds_no_emulator_code architecture.the_symbol_check_finds_the_emulator
  PROPERTIES LABELS unit)

# The tools' command lines: joule::cli, and each binary's --version and usage errors.
joule_unit_test(plot_unit_tests
  SOURCES unit/plot/svg_chart_test.cpp
  LIBS joule::plot)

joule_unit_test(cli_unit_tests
  SOURCES unit/cli/cli_test.cpp
  LIBS joule::cli)
target_compile_definitions(cli_unit_tests PRIVATE JOULED_EXE="$<TARGET_FILE:jouled>" JOULECTL_EXE="$<TARGET_FILE:joulectl>"
  JOULE_PROFILE_EXE="$<TARGET_FILE:joule-profile>" JOULE_VDRIVE_EXE="$<TARGET_FILE:joule-vdrive>")
add_dependencies(cli_unit_tests jouled joulectl joule-profile joule-vdrive)
