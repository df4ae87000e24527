# ttvla_common: seeded RNG, config loading, logging, shutdown handling. No DDS here (see dds/).
file(GLOB TTVLA_COMMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_common ${TTVLA_COMMON_SOURCES})
target_include_directories(ttvla_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_common PUBLIC spdlog::spdlog yaml-cpp Eigen3::Eigen Threads::Threads)
target_compile_definitions(ttvla_common PUBLIC
  TTVLA_SOURCE_ASSETS_DIR="${TTVLA_SOURCE_ASSETS_DIR}"
  TTVLA_SOURCE_DEPLOY_DIR="${TTVLA_SOURCE_DEPLOY_DIR}"
  TTVLA_SOURCE_SIM_DIR="${CMAKE_SOURCE_DIR}/sim"
  TTVLA_SOURCE_MODELS_DIR="${CMAKE_SOURCE_DIR}/models")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dds/CMakeLists.txt)
  add_subdirectory(dds)
endif()
