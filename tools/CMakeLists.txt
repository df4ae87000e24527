# Project tools (not services): the asset generator.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/make_assets.cpp)
  add_executable(ttvla-make-assets make_assets.cpp)
  target_link_libraries(ttvla-make-assets PRIVATE ttvla_sim opencv_imgcodecs yaml-cpp)
endif()

# ttvla-dds-latency: Observation latency between two processes (core in ttvla_dds, latency.h).
if(TARGET ttvla_dds AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dds_latency.cpp)
  add_executable(ttvla-dds-latency dds_latency.cpp)
  target_link_libraries(ttvla-dds-latency PRIVATE ttvla_dds ttvla_common CLI11::CLI11)
endif()

# ttvla-physics-trials: randomized pick-and-place episodes of the scripted expert, physics only.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/physics_trials.cpp)
  add_executable(ttvla-physics-trials physics_trials.cpp)
  target_compile_options(ttvla-physics-trials PRIVATE ${TTVLA_NUMERIC_FLAGS})
  target_link_libraries(ttvla-physics-trials PRIVATE ttvla_sim ttvla_common)
endif()

# ttvla-progress-opencv: a progress estimator of its own (the swap example of docs/PROGRESS.md).
if(TARGET ttvla_dds)
  add_executable(ttvla-progress-opencv progress_opencv.cpp)
  target_link_libraries(ttvla-progress-opencv PRIVATE ttvla_dds ttvla_common CLI11::CLI11 opencv_imgproc)
endif()
