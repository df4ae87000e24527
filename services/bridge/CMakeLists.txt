# ttvla_bridge: every conversion between a topic message (ttvla_idl) and a core type: the cell's
# state (ttvla_sim), the policy's input, actions and adapters (ttvla_policy), the learner's parts
# (ttvla_learner). Shared by the nodes, the benchmarks and the tests, so every side publishes and
# reads exactly the same samples.
add_library(ttvla_bridge src/conversions.cpp)
target_include_directories(ttvla_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_bridge PUBLIC ttvla_sim ttvla_policy ttvla_learner ttvla_dds PRIVATE nlohmann_json::nlohmann_json)
