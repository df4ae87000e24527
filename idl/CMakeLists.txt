# ttvla_idl: the topic types of ttvla.idl. fastddsgen generates the C++ at build time into the
# build tree (never committed); users include <ttvla/msg/ttvla.h> and <ttvla/msg/ttvlaPubSubTypes.h>.
find_program(FASTDDSGEN_EXECUTABLE fastddsgen REQUIRED)

set(TTVLA_IDL_FILE ${CMAKE_CURRENT_SOURCE_DIR}/ttvla.idl)
set(TTVLA_IDL_INCLUDE_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(TTVLA_IDL_OUT_DIR ${TTVLA_IDL_INCLUDE_DIR}/ttvla/msg)
set(TTVLA_IDL_OUTPUTS
  ${TTVLA_IDL_OUT_DIR}/ttvla.h
  ${TTVLA_IDL_OUT_DIR}/ttvla.cxx
  ${TTVLA_IDL_OUT_DIR}/ttvlaPubSubTypes.h
  ${TTVLA_IDL_OUT_DIR}/ttvlaPubSubTypes.cxx)

# fastddsgen needs the -d folder to exist; -replace overwrites the previous generation.
add_custom_command(
  OUTPUT ${TTVLA_IDL_OUTPUTS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${TTVLA_IDL_OUT_DIR}
  COMMAND ${FASTDDSGEN_EXECUTABLE} -replace -d ${TTVLA_IDL_OUT_DIR} ${TTVLA_IDL_FILE}
  DEPENDS ${TTVLA_IDL_FILE}
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  COMMENT "fastddsgen: generating the ttvla topic types from ttvla.idl"
  VERBATIM)

add_library(ttvla_idl ${TTVLA_IDL_OUTPUTS})
target_include_directories(ttvla_idl PUBLIC ${TTVLA_IDL_INCLUDE_DIR})
target_link_libraries(ttvla_idl PUBLIC fastrtps fastcdr)
# Generated code is not ours to lint.
target_compile_options(ttvla_idl PRIVATE -w)
set_target_properties(ttvla_idl PROPERTIES POSITION_INDEPENDENT_CODE ON)
