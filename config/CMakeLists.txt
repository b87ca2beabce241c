# joule::config: jouled's YAML configuration into plain structs, checked before the bus is touched,
# and the strict YAML reader that joule-vdrive's file uses too.
find_package(yaml-cpp REQUIRED)
add_library(joule_config src/config.cpp src/strict_yaml.cpp)
add_library(joule::config ALIAS joule_config)
target_include_directories(joule_config PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(joule_config PUBLIC joule::profiles joule::drives yaml-cpp PRIVATE joule::warnings)
install(FILES joule.yaml demo.yaml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/joule)
