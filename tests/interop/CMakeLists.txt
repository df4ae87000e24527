# Interop with another DDS vendor: Cyclone DDS (Debian's cyclonedds-dev, cyclonedds-tools) compiles
# idl/ttvla.idl with its own idlc, and a Cyclone participant built from those types takes part in
# an eval. Skipped, with a message, where Cyclone is not installed (deploy/install-deps.sh installs it).
find_package(CycloneDDS CONFIG QUIET)
find_program(TTVLA_CYCLONE_IDLC idlc)
if(NOT CycloneDDS_FOUND OR NOT TTVLA_CYCLONE_IDLC)
  message(STATUS "ttvla: Cyclone DDS or its idlc not found: the interop tests are not built")
  return()
endif()

# -x final: our types are final (Fast DDS's default); pinned so a newer idlc's default does not drift.
set(generated ${CMAKE_CURRENT_BINARY_DIR}/cyclone)
add_custom_command(
  OUTPUT ${generated}/ttvla.c ${generated}/ttvla.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${generated}
  COMMAND ${TTVLA_CYCLONE_IDLC} -x final -l c -o ${generated} ${CMAKE_SOURCE_DIR}/idl/ttvla.idl
  DEPENDS ${CMAKE_SOURCE_DIR}/idl/ttvla.idl
  COMMENT "Cyclone idlc: idl/ttvla.idl -> C types")
add_executable(ttvla-cyclone-progress cyclone_progress.c ${generated}/ttvla.c)
target_include_directories(ttvla-cyclone-progress PRIVATE ${generated})
target_link_libraries(ttvla-cyclone-progress PRIVATE CycloneDDS::ddsc)

add_executable(ttvla_tests_interop test_cyclone.cpp)
target_link_libraries(ttvla_tests_interop PRIVATE ttvla_dds nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_compile_definitions(ttvla_tests_interop PRIVATE TTVLA_BINARY_DIR="${CMAKE_BINARY_DIR}"
                           TTVLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}" TTVLA_CYCLONE_IDLC="${TTVLA_CYCLONE_IDLC}")
add_dependencies(ttvla_tests_interop ttvla-cyclone-progress)
gtest_discover_tests(ttvla_tests_interop PROPERTIES LABELS system DISCOVERY_TIMEOUT 60)
