add_executable(ttvla-reward main.cpp)
target_link_libraries(ttvla-reward PRIVATE ttvla_progress ttvla_policy ttvla_dds ttvla_common CLI11::CLI11)
