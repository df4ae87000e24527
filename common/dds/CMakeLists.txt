# ttvla_dds: the DDS backbone (participant from XML profiles, typed validated endpoints over the
# topic contract, shared-memory hygiene, the Observation latency benchmark core).
file(GLOB TTVLA_DDS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_dds ${TTVLA_DDS_SOURCES})
target_include_directories(ttvla_dds PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ttvla_dds PUBLIC ttvla_common ttvla_idl fastrtps fastcdr)
