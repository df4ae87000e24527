# ttvla_expert: the scripted expert as a policy on DDS (ExpertNode); ttvla-expert wires it to a
# participant from its command line.
add_library(ttvla_expert src/node.cpp)
target_include_directories(ttvla_expert PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_expert PUBLIC ttvla_sim ttvla_dds PRIVATE ttvla_bridge)
add_executable(ttvla-expert main.cpp)
target_link_libraries(ttvla-expert PRIVATE ttvla_expert ttvla_common CLI11::CLI11)
