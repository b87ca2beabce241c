# SPDX-License-Identifier: Apache-2.0
# joule::canopen: the master side of CANopen: CAN transport and the CiA 301 services a master uses.
# Standard library and Linux headers only. The drive side (joule::canopen_slave) is in slave/.
add_library(joule_canopen
  src/frame.cpp
  src/hex.cpp
  src/bus_error.cpp
  src/bus.cpp
  src/tx_retry.cpp
  src/socketcan_bus.cpp
  src/kernel_sync.cpp
  src/loopback_bus.cpp
  src/candump_log.cpp
  src/sdo_abort.cpp
  src/sdo_client.cpp
  src/nmt.cpp
  src/emcy.cpp
  src/pdo.cpp
  src/eds.cpp
  src/data_type.cpp
  src/trace.cpp
  src/master.cpp)
add_library(joule::canopen ALIAS joule_canopen)
target_include_directories(joule_canopen PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(joule_canopen PUBLIC cxx_std_20)
target_link_libraries(joule_canopen PRIVATE joule::warnings)

add_subdirectory(slave)
