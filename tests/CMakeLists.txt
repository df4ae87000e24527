# Tests: one GoogleTest executable per folder; ctest labels unit / integration / system / long.
include(GoogleTest)

# ttvla_add_test_folder(<folder> <label> <libs...>): every test_*.cpp in <folder> becomes one
# executable whose tests are discovered individually and labelled.
function(ttvla_add_test_folder folder label)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/test_*.cpp)
  if(NOT sources)
    return()
  endif()
  string(REPLACE "/" "_" name "ttvla_tests_${folder}")
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE TTVLA_BINARY_DIR="${CMAKE_BINARY_DIR}"
                                             TTVLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

ttvla_add_test_folder(unit/common unit ttvla_common)
ttvla_add_test_folder(unit/openpi unit ttvla_openpi)
# zlib's crc32 is the tests' independent reference for the writer's CRCs (ISA-L).
find_package(ZLIB REQUIRED)
ttvla_add_test_folder(unit/mcap unit ttvla_mcap ZLIB::ZLIB)
ttvla_add_test_folder(unit/sim unit ttvla_sim zstd::libzstd_shared)
if(TARGET ttvla_policy)
  ttvla_add_test_folder(unit/policy unit ttvla_policy opencv_imgproc)
endif()
if(TARGET ttvla_learner)
  ttvla_add_test_folder(unit/learner unit ttvla_learner ttvla_policy nlohmann_json::nlohmann_json)
endif()
if(TARGET ttvla_progress)
  ttvla_add_test_folder(unit/progress unit ttvla_progress)
endif()
if(TARGET ttvla_dds)
  ttvla_add_test_folder(unit/dds unit ttvla_dds)
  ttvla_add_test_folder(unit/bridge unit ttvla_bridge)
  ttvla_add_test_folder(unit/orchestrator unit ttvla_orchestrator)
  ttvla_add_test_folder(integration integration ttvla_record ttvla_dds ttvla_sim ttvla_policy ttvla_bridge
                        ttvla_sim_node ttvla_inference ttvla_reward ttvla_learner_node nlohmann_json::nlohmann_json)
  ttvla_add_test_folder(system system ttvla_bridge ttvla_dds ttvla_sim ttvla_policy nlohmann_json::nlohmann_json)
  add_subdirectory(interop)
  if(TTVLA_FUZZ)
    add_subdirectory(fuzz)
  endif()
endif()

# The `ttvla` command's eval options and results.json's header (report_header), built from the
# command's own sources: no library holds them; and `ttvla verify-reference`, run.
if(TARGET ttvla)
  ttvla_add_test_folder(unit/cli unit ttvla_orchestrator ttvla_dds ttvla_sim ttvla_learner ttvla_policy ttvla_common
                        CLI11::CLI11 nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
  target_sources(ttvla_tests_unit_cli PRIVATE ${CMAKE_SOURCE_DIR}/cli/cmd_eval.cpp ${CMAKE_SOURCE_DIR}/cli/eval_report.cpp
                                              ${CMAKE_SOURCE_DIR}/cli/plot.cpp ${CMAKE_SOURCE_DIR}/cli/process.cpp)
  target_include_directories(ttvla_tests_unit_cli PRIVATE ${CMAKE_SOURCE_DIR}/cli)
  # test_verify_reference.cpp runs the command itself (its exit status is the verdict).
  add_dependencies(ttvla_tests_unit_cli ttvla)
endif()

# The deployment files, checked without docker (docker does not run on the CI machines).
add_test(NAME Deploy.ComposeFileValidatesAndRunsBuiltPrograms
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/check_compose.py ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(Deploy.ComposeFileValidatesAndRunsBuiltPrograms PROPERTIES LABELS integration)
