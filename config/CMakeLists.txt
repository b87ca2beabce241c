# SPDX-License-Identifier: Apache-2.0
# joule::config: jouled's YAML configuration into plain structs, checked before the bus is touched,
# and the strict YAML reader that joule-vdrive's file uses too.
find_package(yaml-cpp REQUIRED)
add_library(joule_config src/config.cpp src/bus_timing.cpp src/strict_yaml.cpp)
add_library(joule::config ALIAS joule_config)
target_include_directories(joule_config PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(joule_config PUBLIC joule::profiles joule::drives yaml-cpp PRIVATE joule::warnings)
# The installed demo.yaml names the installed EDS (in the tree it is ../drives/joule-vdrive.eds).
file(READ demo.yaml demo)
string(REPLACE "../drives/joule-vdrive.eds" "${CMAKE_INSTALL_FULL_DATADIR}/joule/joule-vdrive.eds" demo "${demo}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/demo.yaml "${demo}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS demo.yaml)
install(FILES joule.yaml sim.yaml ${CMAKE_CURRENT_BINARY_DIR}/demo.yaml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/joule)
install(FILES ${PROJECT_SOURCE_DIR}/drives/joule-vdrive.eds DESTINATION ${CMAKE_INSTALL_DATADIR}/joule)
