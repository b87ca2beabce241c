# SPDX-License-Identifier: Apache-2.0
# joule::plot: SVG charts a person can read (ticks, grid and units on both axes, signed values, a
# legend, every series visible): joule-profile's plots and identify's torque plot.
add_library(joule_plot src/svg_chart.cpp)
add_library(joule::plot ALIAS joule_plot)
target_include_directories(joule_plot PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(joule_plot PUBLIC cxx_std_20)
target_link_libraries(joule_plot PRIVATE joule::warnings)
