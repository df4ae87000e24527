# Fuzz targets (libFuzzer, with AddressSanitizer and UndefinedBehaviorSanitizer): one per input a
# process reads from outside. Built only with -DTTVLA_FUZZ=ON and clang (scripts/fuzz.sh, which
# also runs the long campaign). ctest label `fuzz`: seeds made by ttvla-fuzz-seeds, then each
# target briefly (TTVLA_FUZZ_SECONDS), then the kept regression inputs (tests/fuzz/regressions/).
set(TTVLA_FUZZ_SECONDS 10 CACHE STRING "seconds per fuzz target in the ctest run")
set(seeds ${CMAKE_CURRENT_BINARY_DIR}/seeds)
set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus)

add_executable(ttvla-fuzz-seeds seeds.cpp)
target_link_libraries(ttvla-fuzz-seeds PRIVATE ttvla_bridge ttvla_record ttvla_openpi ttvla_orchestrator ttvla_policy)
target_compile_definitions(ttvla-fuzz-seeds PRIVATE TTVLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_test(NAME Fuzz.Seeds COMMAND ttvla-fuzz-seeds ${seeds})
set_tests_properties(Fuzz.Seeds PROPERTIES LABELS fuzz FIXTURES_SETUP fuzz_seeds)

function(ttvla_fuzz_target name)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_test(NAME Fuzz.${name}
           COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1
                   $<TARGET_FILE:fuzz_${name}> -max_total_time=${TTVLA_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=2048
                   -malloc_limit_mb=1024 -print_final_stats=1 -artifact_prefix=${CMAKE_BINARY_DIR}/fuzz-findings/${name}-
                   ${corpus}/${name} ${seeds}/${name})
  set_tests_properties(Fuzz.${name} PROPERTIES LABELS fuzz FIXTURES_REQUIRED fuzz_seeds)
  set(kept ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  if(EXISTS ${kept})
    add_test(NAME Fuzz.${name}.Regressions COMMAND $<TARGET_FILE:fuzz_${name}> -runs=0 -rss_limit_mb=2048 -malloc_limit_mb=1024 ${kept})
    set_tests_properties(Fuzz.${name}.Regressions PROPERTIES LABELS fuzz)
  endif()
  file(MAKE_DIRECTORY ${corpus}/${name} ${CMAKE_BINARY_DIR}/fuzz-findings)
endfunction()

ttvla_fuzz_target(topic_cdr ttvla_record ttvla_dds)
ttvla_fuzz_target(lora_delta ttvla_bridge ttvla_record ttvla_dds ttvla_policy)
ttvla_fuzz_target(safetensors ttvla_policy)
ttvla_fuzz_target(mcap ttvla_mcap)
ttvla_fuzz_target(yaml ttvla_sim ttvla_openpi)
ttvla_fuzz_target(ledger ttvla_orchestrator)
ttvla_fuzz_target(openpi_reply ttvla_openpi)
