find_package(benchmark REQUIRED)
add_executable(profiles_bench profiles_bench.cpp)
target_link_libraries(profiles_bench PRIVATE joule::profiles benchmark::benchmark joule::warnings)
