# ttvla_mcap: MCAP (spec v1) files, written by the recorder and read back by tools and tests.
# Plain C++ (zstd for chunks, ISA-L for CRC-32); no DDS in here.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ISAL REQUIRED IMPORTED_TARGET libisal)
file(GLOB TTVLA_MCAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_mcap STATIC ${TTVLA_MCAP_SOURCES})
target_include_directories(ttvla_mcap PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                      PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ttvla_mcap PRIVATE zstd::libzstd_shared PkgConfig::ISAL)
set_target_properties(ttvla_mcap PROPERTIES POSITION_INDEPENDENT_CODE ON)
