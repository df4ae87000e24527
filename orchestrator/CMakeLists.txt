# ttvla_orchestrator: the parts of `ttvla eval`, one job each: the run ledger (episodes.jsonl,
# resume, shards, the workers' merge), the supervisor of local services, the episode client
# (the episode protocol over DDS), the warm-up check and the learner's update log. The command
# (cli/cmd_eval.cpp) wires them; the reports are cli/eval_report.h.
file(GLOB TTVLA_ORCHESTRATOR_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(ttvla_orchestrator ${TTVLA_ORCHESTRATOR_SOURCES})
target_include_directories(ttvla_orchestrator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ttvla_orchestrator PUBLIC ttvla_dds ttvla_common nlohmann_json::nlohmann_json)
