# SPDX-License-Identifier: Apache-2.0
# joule::vdrive: the emulator: the drive side of CiA 402, the motor and servo models, the virtual
# drive on joule::canopen_slave, and joule-vdrive. Production code never links it.
find_package(nlohmann_json REQUIRED)
add_library(joule_vdrive src/virtual_drive.cpp src/dictionary.cpp src/profile_modes.cpp src/config.cpp src/cia402_slave.cpp src/motor_model.cpp src/homing.cpp
  src/servo_loop.cpp src/dc_link.cpp)
add_library(joule::vdrive ALIAS joule_vdrive)
target_include_directories(joule_vdrive PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(joule_vdrive PUBLIC joule::drives joule::canopen_slave joule::canopen joule::config PRIVATE nlohmann_json::nlohmann_json joule::warnings)

find_package(CLI11 REQUIRED)
add_executable(joule-vdrive tools/joule_vdrive.cpp)
target_link_libraries(joule-vdrive PRIVATE joule::vdrive joule::cli joule::warnings)
install(TARGETS joule-vdrive RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# joule-sim.so: the drives as a module that jouled loads for bus.interface: sim (it links none
# of this itself). Installed beside jouled's other files; jouled knows both places.
add_library(joule-sim MODULE sim/sim_module.cpp)
set_target_properties(joule-sim PROPERTIES PREFIX "" CXX_VISIBILITY_PRESET hidden)
target_link_libraries(joule-sim PRIVATE joule::vdrive joule::warnings)
install(TARGETS joule-sim LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/joule)
