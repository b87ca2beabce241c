# SPDX-License-Identifier: Apache-2.0
find_package(benchmark REQUIRED)
add_executable(profiles_bench profiles_bench.cpp)
target_link_libraries(profiles_bench PRIVATE joule::profiles benchmark::benchmark joule::warnings)
add_executable(cycle_bench cycle_bench.cpp)
target_link_libraries(cycle_bench PRIVATE joule::drives joule::vdrive benchmark::benchmark joule::warnings)
add_executable(daemon_cycle_bench daemon_cycle_bench.cpp)
target_link_libraries(daemon_cycle_bench PRIVATE joule::daemon benchmark::benchmark joule::warnings)
