# SPDX-License-Identifier: Apache-2.0
# Warning flags as an INTERFACE target that every joule target links privately.
add_library(joule_warnings INTERFACE)
add_library(joule::warnings ALIAS joule_warnings)
target_compile_options(joule_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wconversion -Wsign-conversion -Wshadow
  -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual
  -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
if(JOULE_WERROR)
  target_compile_options(joule_warnings INTERFACE -Werror)
endif()
