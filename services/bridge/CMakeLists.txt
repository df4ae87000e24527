# ttvla_bridge: converts the cores' state to topic messages (ttvla_idl): the cell's state
# (ttvla_sim) and the policy's adapters (ttvla_policy). Shared by the services and the
# benchmarks, so every side publishes and reads exactly the same samples.
add_library(ttvla_bridge src/sim_messages.cpp src/lora_messages.cpp)
target_include_directories(ttvla_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_bridge PUBLIC ttvla_sim ttvla_policy ttvla_dds PRIVATE nlohmann_json::nlohmann_json)
