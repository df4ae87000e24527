add_executable(ttvla-inference main.cpp)
target_link_libraries(ttvla-inference PRIVATE ttvla_bridge ttvla_policy ttvla_dds ttvla_common CLI11::CLI11)
