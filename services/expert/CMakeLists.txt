add_executable(ttvla-expert main.cpp)
target_link_libraries(ttvla-expert PRIVATE ttvla_sim ttvla_dds ttvla_common CLI11::CLI11)
