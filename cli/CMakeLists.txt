# SPDX-License-Identifier: Apache-2.0
# joule::cli: what joule's command-line tools share (CLI11): --version, and usage errors that exit
# 2 with what was wrong ("unknown command 'mvoe'; did you mean 'move'?").
find_package(CLI11 REQUIRED)
add_library(joule_cli src/cli.cpp)
add_library(joule::cli ALIAS joule_cli)
target_include_directories(joule_cli PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(joule_cli PRIVATE JOULE_VERSION="${PROJECT_VERSION}")
target_link_libraries(joule_cli PUBLIC CLI11::CLI11 PRIVATE joule::warnings)
