# ttvla_sim: the simulated cell as a plain library (physics, renderer, assets, tasks, expert).
# No DDS in here: the ttvla-sim service (services/sim) wires it to topics.
file(GLOB TTVLA_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_sim ${TTVLA_SIM_SOURCES})
target_include_directories(ttvla_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(ttvla_sim PRIVATE GL_GLEXT_PROTOTYPES)
target_link_libraries(ttvla_sim
  PUBLIC ttvla_common Eigen3::Eigen opencv_core opencv_imgproc
  PRIVATE PkgConfig::ODE PkgConfig::OSMESA assimp::assimp opencv_imgcodecs yaml-cpp
          zstd::libzstd_shared nlohmann_json::nlohmann_json)
