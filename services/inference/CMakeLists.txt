# ttvla_inference: the policy's protocol on DDS (InferenceNode); ttvla-inference wires it to a
# participant from its command line.
add_library(ttvla_inference src/node.cpp)
target_include_directories(ttvla_inference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_inference PUBLIC ttvla_policy ttvla_dds PRIVATE ttvla_bridge)
add_executable(ttvla-inference main.cpp)
target_link_libraries(ttvla-inference PRIVATE ttvla_inference ttvla_common CLI11::CLI11)
