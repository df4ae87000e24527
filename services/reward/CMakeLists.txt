# ttvla_reward: the progress service's protocol on DDS (RewardNode, oracle or learned);
# ttvla-reward wires it to a participant from its command line.
add_library(ttvla_reward src/node.cpp)
target_include_directories(ttvla_reward PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_reward PUBLIC ttvla_progress ttvla_dds PRIVATE ttvla_bridge)
add_executable(ttvla-reward main.cpp)
target_link_libraries(ttvla-reward PRIVATE ttvla_reward ttvla_policy ttvla_common CLI11::CLI11)
