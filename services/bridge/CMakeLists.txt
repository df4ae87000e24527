# ttvla_bridge: converts the cell's state (ttvla_sim) to topic messages (ttvla_idl). Shared by the
# ttvla-sim service and the benchmarks, so both publish exactly the same samples.
add_library(ttvla_bridge src/sim_messages.cpp)
target_include_directories(ttvla_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_bridge PUBLIC ttvla_sim ttvla_dds)
