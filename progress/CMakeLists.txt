# ttvla_progress: the learned progress estimator (model, per-episode scoring, offline training).
# A core library: no DDS and no simulator in here; services/reward wraps it.
file(GLOB TTVLA_PROGRESS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_progress ${TTVLA_PROGRESS_SOURCES})
target_include_directories(ttvla_progress PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_progress PUBLIC ttvla_policy ttvla_common Eigen3::Eigen
                                     PRIVATE nlohmann_json::nlohmann_json opencv_imgproc)
