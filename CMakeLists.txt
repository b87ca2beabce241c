# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.25)
project(joule VERSION 0.1.0 LANGUAGES CXX
  DESCRIPTION "CAN-bus drive controller daemon with energy-optimal motion profiles")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The libraries also go into joule-sim.so, the simulation module jouled loads at run time.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)

option(JOULE_BUILD_TESTS "Build the unit and vcan tests" ON)
option(JOULE_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
if(DEFINED ENV{CI} AND "$ENV{CI}" STREQUAL "true")
  set(_joule_werror_default ON)
else()
  set(_joule_werror_default OFF)
endif()
option(JOULE_WERROR "Treat compiler warnings as errors (default ON when CI=true)" ${_joule_werror_default})

include(cmake/JouleWarnings.cmake)

# Dependencies point one way: profiles and canopen at the bottom, daemon on top.
add_subdirectory(cli)
add_subdirectory(plot)
add_subdirectory(profiles)
add_subdirectory(canopen)
add_subdirectory(drives)
add_subdirectory(config)
add_subdirectory(vdrive)
add_subdirectory(daemon)
add_subdirectory(systemd)
add_subdirectory(contrib)
add_subdirectory(man)
add_subdirectory(python)

# jouled and joulectl link no emulator code (the simulated bus loads joule-sim.so at run time).
include(cmake/JouleLinkCheck.cmake)
joule_forbid_links(TARGETS jouled joulectl joule_daemon
                   FORBIDDEN joule::vdrive joule::canopen_slave joule-sim)

if(JOULE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(JOULE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
