# ttvla_record: MCAP recording and replay of the ttvla topics (Recorder, Replayer), the CDR codec
# of the contract types and their JSON form (`ttvla topic echo`, `ttvla mcap`).
# The recordings carry idl/ttvla.idl as their schema: it is compiled in, regenerated on change.
set(TTVLA_RECORD_IDL_CPP ${CMAKE_CURRENT_BINARY_DIR}/contract_idl.cpp)
add_custom_command(
  OUTPUT ${TTVLA_RECORD_IDL_CPP}
  COMMAND ${CMAKE_COMMAND} -DIDL=${CMAKE_SOURCE_DIR}/idl/ttvla.idl -DOUT=${TTVLA_RECORD_IDL_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_idl.cmake
  DEPENDS ${CMAKE_SOURCE_DIR}/idl/ttvla.idl ${CMAKE_CURRENT_SOURCE_DIR}/embed_idl.cmake
  COMMENT "embedding ttvla.idl as the recordings' schema"
  VERBATIM)
file(GLOB TTVLA_RECORD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_record ${TTVLA_RECORD_SOURCES} ${TTVLA_RECORD_IDL_CPP})
target_include_directories(ttvla_record PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_record PUBLIC ttvla_dds ttvla_mcap nlohmann_json::nlohmann_json)
