# ttvla_common: seeded RNG, config loading, logging, shutdown handling. No DDS here (see dds/).
file(GLOB TTVLA_COMMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(FILTER TTVLA_COMMON_SOURCES EXCLUDE REGEX "simd_guard\\.cpp$")
add_library(ttvla_common ${TTVLA_COMMON_SOURCES})
# The SIMD guard runs before main in every executable that uses ttvla_common (directly or not):
# an interface source, since a static library's object nobody references would not be linked.
add_library(ttvla_simd_guard OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/simd_guard.cpp)
target_sources(ttvla_common INTERFACE $<TARGET_OBJECTS:ttvla_simd_guard>)
target_include_directories(ttvla_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_common PUBLIC spdlog::spdlog yaml-cpp Eigen3::Eigen Threads::Threads)
target_compile_definitions(ttvla_common PUBLIC
  TTVLA_SOURCE_ASSETS_DIR="${TTVLA_SOURCE_ASSETS_DIR}"
  TTVLA_SOURCE_DEPLOY_DIR="${TTVLA_SOURCE_DEPLOY_DIR}"
  TTVLA_SOURCE_SIM_DIR="${CMAKE_SOURCE_DIR}/sim"
  TTVLA_SOURCE_MODELS_DIR="${CMAKE_SOURCE_DIR}/models")

add_subdirectory(mcap)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dds/CMakeLists.txt)
  add_subdirectory(dds)
  add_subdirectory(record)
endif()
