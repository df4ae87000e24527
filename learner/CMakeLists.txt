# ttvla_learner: the learner core of test-time RL (value-free PPO, GAE, the transition join, the
# PyTorch reference solver). A core library: no DDS here; services/learner wraps it.
file(GLOB TTVLA_LEARNER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_learner ${TTVLA_LEARNER_SOURCES})
target_include_directories(ttvla_learner PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_learner PUBLIC ttvla_policy ttvla_common Eigen3::Eigen nlohmann_json::nlohmann_json)
