# ttvla_policy: the compact VLA on Eigen (layers with exact backward, LoRA, AdamW, tokenizers,
# safetensors weights). A core library: no DDS and no simulator in here.
file(GLOB TTVLA_POLICY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_policy ${TTVLA_POLICY_SOURCES})
target_include_directories(ttvla_policy PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_policy PUBLIC ttvla_common Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)

# Timings of the model on this machine (forward at batch 1, LoRA backward over K = 8).
add_executable(ttvla_policy_bench ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_policy.cpp)
target_link_libraries(ttvla_policy_bench PRIVATE ttvla_policy)
