add_executable(ttvla-policy-bridge main.cpp)
target_link_libraries(ttvla-policy-bridge PRIVATE ttvla_openpi ttvla_dds ttvla_common CLI11::CLI11)
