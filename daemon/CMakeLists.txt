# daemon/: jouled (issue 6) and joulectl. Today joulectl's direct mode only.
find_package(CLI11 REQUIRED)
add_executable(joulectl joulectl/main.cpp joulectl/direct.cpp)
target_link_libraries(joulectl PRIVATE joule::canopen joule::drives CLI11::CLI11 joule::warnings)
install(TARGETS joulectl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
