add_executable(ttvla-sim main.cpp)
target_link_libraries(ttvla-sim PRIVATE ttvla_bridge ttvla_sim ttvla_dds ttvla_common CLI11::CLI11)
