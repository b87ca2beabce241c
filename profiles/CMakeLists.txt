# SPDX-License-Identifier: Apache-2.0
# joule::profiles: acc/dec profiles, their energy, energy-optimal timing, and the motor's
# identification from a run (Eigen). Pure computation.
add_library(joule_profiles
  src/kind.cpp
  src/stop_ramp.cpp
  src/from_state.cpp
  src/scurve_from_state.cpp
  src/waypoints.cpp
  src/arc.cpp
  src/profile.cpp
  src/shape.cpp
  src/optimal.cpp
  src/energy.cpp
  src/plan.cpp
  src/battery_shape.cpp
  src/timing_search.cpp
  src/paper_table.cpp
  src/identify.cpp)
add_library(joule::profiles ALIAS joule_profiles)
target_include_directories(joule_profiles PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(joule_profiles PUBLIC cxx_std_20)
find_package(Eigen3 REQUIRED NO_MODULE)
target_link_libraries(joule_profiles PRIVATE Eigen3::Eigen joule::warnings)

find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
add_executable(joule-profile tools/joule_profile.cpp tools/svg_plot.cpp)
target_link_libraries(joule-profile PRIVATE joule::profiles joule::plot joule::cli nlohmann_json::nlohmann_json joule::warnings)
install(TARGETS joule-profile RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
