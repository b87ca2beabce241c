# SPDX-License-Identifier: Apache-2.0
# man/: the man pages, built from man/*.md and the README sections they include (scripts/man,
# go-md2man): jouled(8), joulectl(1), joule-vdrive(1), joule-profile(1), joule.yaml(5).
find_program(JOULE_GO_MD2MAN go-md2man)
if(NOT JOULE_GO_MD2MAN)
  message(FATAL_ERROR "go-md2man is missing (Debian package go-md2man): scripts/test and scripts/demo install it")
endif()
find_package(Python3 COMPONENTS Interpreter REQUIRED)
set(JOULE_MAN_PAGES jouled.8 joulectl.1 joule-vdrive.1 joule-profile.1 joule.yaml.5)
set(JOULE_MAN_DIR ${CMAKE_CURRENT_BINARY_DIR} PARENT_SCOPE)
list(TRANSFORM JOULE_MAN_PAGES PREPEND ${CMAKE_CURRENT_BINARY_DIR}/ OUTPUT_VARIABLE outputs)
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.md)
add_custom_command(OUTPUT ${outputs}
  COMMAND ${CMAKE_COMMAND} -E env JOULECTL=$<TARGET_FILE:joulectl>
    $<TARGET_FILE:Python3::Interpreter> ${PROJECT_SOURCE_DIR}/scripts/man ${CMAKE_CURRENT_BINARY_DIR} ${PROJECT_VERSION}
  DEPENDS ${sources} ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/scripts/man joulectl
  COMMENT "man pages from man/*.md and the README")
add_custom_target(man ALL DEPENDS ${outputs})
foreach(page ${JOULE_MAN_PAGES})
  string(REGEX MATCH "[0-9]$" section ${page})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/${page} DESTINATION ${CMAKE_INSTALL_MANDIR}/man${section})
endforeach()
