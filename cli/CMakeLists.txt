# The `ttvla` command.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  file(GLOB TTVLA_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  add_executable(ttvla ${TTVLA_CLI_SOURCES})
  target_link_libraries(ttvla PRIVATE ttvla_orchestrator ttvla_bridge ttvla_sim ttvla_dds ttvla_record ttvla_common ttvla_learner ttvla_progress ttvla_policy
                                      ttvla_openpi CLI11::CLI11 nlohmann_json::nlohmann_json opencv_imgcodecs opencv_videoio)
  # The benchmarks find the PyTorch twin script in the source tree.
  target_compile_definitions(ttvla PRIVATE TTVLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}" TTVLA_VERSION="${PROJECT_VERSION}")
endif()
