# ttvla_policy: the compact VLA on Eigen (layers with exact backward, LoRA, AdamW, tokenizers,
# safetensors weights). A core library: no DDS and no simulator in here.
file(GLOB TTVLA_POLICY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_policy ${TTVLA_POLICY_SOURCES})
target_include_directories(ttvla_policy PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_policy PUBLIC ttvla_common Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
# Timings: `ttvla bench policy` (cli/cmd_bench_policy.cpp) against bench/torch_compact_vla.py.
