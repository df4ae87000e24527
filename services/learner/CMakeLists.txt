add_executable(ttvla-learner main.cpp)
target_link_libraries(ttvla-learner PRIVATE ttvla_bridge ttvla_learner ttvla_policy ttvla_dds ttvla_common CLI11::CLI11)
