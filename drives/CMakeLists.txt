# SPDX-License-Identifier: Apache-2.0
# joule::drives: the master-side CiA 402 driver, on top of joule::canopen.
add_library(joule_drives
  src/cia402.cpp
  src/enabler.cpp
  src/units.cpp
  src/setup.cpp
  src/feedback_trust.cpp
  src/cyclic_drive.cpp
  src/eds_check.cpp)
add_library(joule::drives ALIAS joule_drives)
target_include_directories(joule_drives PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(joule_drives PUBLIC cxx_std_20)
target_link_libraries(joule_drives PUBLIC joule::canopen PRIVATE joule::warnings)
