# ttvla_learner_node: the learner's protocol on DDS (LearnerNode); ttvla-learner wires it to a
# participant from its command line.
add_library(ttvla_learner_node src/node.cpp)
target_include_directories(ttvla_learner_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_learner_node PUBLIC ttvla_learner ttvla_policy ttvla_dds
                      PRIVATE ttvla_bridge nlohmann_json::nlohmann_json)
add_executable(ttvla-learner main.cpp)
target_link_libraries(ttvla-learner PRIVATE ttvla_learner_node ttvla_policy ttvla_common CLI11::CLI11)
