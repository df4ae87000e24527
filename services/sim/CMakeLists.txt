# ttvla_sim_node: the cell's episode protocol on DDS (SimNode); ttvla-sim wires it to a
# participant from its command line.
add_library(ttvla_sim_node src/node.cpp)
target_include_directories(ttvla_sim_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_sim_node PUBLIC ttvla_sim ttvla_dds PRIVATE ttvla_bridge)
add_executable(ttvla-sim main.cpp)
target_link_libraries(ttvla-sim PRIVATE ttvla_sim_node ttvla_common CLI11::CLI11)
