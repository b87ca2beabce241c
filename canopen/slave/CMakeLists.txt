# SPDX-License-Identifier: Apache-2.0
# joule::canopen_slave: the drive side of CiA 301 (object dictionary, SDO server, NMT slave, PDO
# slave, EMCY producer). Only the emulator uses it: jouled and joulectl must not link it.
add_library(joule_canopen_slave
  src/sdo_server.cpp
  src/dictionary.cpp
  src/nmt_slave.cpp
  src/pdo_slave.cpp
  src/emcy_producer.cpp)
add_library(joule::canopen_slave ALIAS joule_canopen_slave)
target_include_directories(joule_canopen_slave PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(joule_canopen_slave PUBLIC joule::canopen PRIVATE joule::warnings)
