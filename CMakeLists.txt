# ttvla: test-time reinforcement learning of vision-language-action policies over DDS.
cmake_minimum_required(VERSION 3.22)
project(ttvla VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# All executables (the `ttvla` command and the services it starts) land in build/bin.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Numeric code is built with optimisation and the widest SIMD level the build host runs:
# TTVLA_SIMD=auto (default) picks x86-64-v4 (AVX-512) where the host has it, else x86-64-v3
# (AVX2 + FMA), else x86-64. The policy's convolutions run ~1.9x faster at v4 than at v3 on these
# machines (docs/RESULTS.md). Binaries for other machines (images, fleets) set the level
# explicitly, e.g. -DTTVLA_SIMD=x86-64-v3; a binary started on a CPU without its level stops
# with that advice (common/src/simd_guard.cpp) instead of dying on an illegal instruction.
set(TTVLA_SIMD "auto" CACHE STRING "SIMD level passed to -march (auto, x86-64, x86-64-v3, x86-64-v4, native)")
if(TTVLA_SIMD STREQUAL "auto")
  # The start-up guard decides: built at a level, it exits 0 only on a CPU that runs that level.
  file(WRITE ${CMAKE_BINARY_DIR}/simd_probe/main.cpp "int main() { return 0; }\n")
  set(TTVLA_SIMD_LEVEL x86-64)
  foreach(level x86-64-v4 x86-64-v3)
    try_run(TTVLA_SIMD_PROBE_RUN_${level} TTVLA_SIMD_PROBE_BUILD_${level} ${CMAKE_BINARY_DIR}/simd_probe/${level}
            SOURCES ${CMAKE_SOURCE_DIR}/common/src/simd_guard.cpp ${CMAKE_BINARY_DIR}/simd_probe/main.cpp
            COMPILE_DEFINITIONS -march=${level})
    if(TTVLA_SIMD_PROBE_BUILD_${level} AND TTVLA_SIMD_PROBE_RUN_${level} EQUAL 0)
      set(TTVLA_SIMD_LEVEL ${level})
      break()
    endif()
  endforeach()
else()
  set(TTVLA_SIMD_LEVEL ${TTVLA_SIMD})
endif()
message(STATUS "ttvla SIMD level: -march=${TTVLA_SIMD_LEVEL} (TTVLA_SIMD=${TTVLA_SIMD})")
if(TTVLA_SIMD_LEVEL MATCHES "v4|native" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12's own avx512fintrin.h warns inside Eigen's packet code (GCC bug 105593): noise.
  add_compile_options(-Wno-maybe-uninitialized)
endif()
# The flags apply to every target, not only the numeric ones: Eigen's fixed-size types change
# alignment (16, 32 or 64 bytes) with the SIMD level, so a struct holding one (Env, Camera, ...)
# would have a different layout in a translation unit built without them (an ODR/ABI break).
set(TTVLA_NUMERIC_FLAGS -O3 -march=${TTVLA_SIMD_LEVEL})
# Eigen puts a product's packing buffers on the stack below this size and on the heap above it.
# At AVX-512 the policy's convolution GEMMs need ~144 KiB, over the 128 KiB default: without
# this, every forward would allocate (the serving path must not). Global, like the SIMD flags,
# so that every translation unit instantiates Eigen the same way. TTVLA_SIMD_LEVEL names the
# level in benchmark reports and in the start-up guard's message.
add_compile_definitions(EIGEN_STACK_ALLOCATION_LIMIT=524288 TTVLA_SIMD_LEVEL="${TTVLA_SIMD_LEVEL}")
# Designated initializers leave defaulted members out on purpose: no missing-initializer noise.
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers ${TTVLA_NUMERIC_FLAGS})

find_package(PkgConfig REQUIRED)
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(assimp REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(zstd REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)

# Where the shipped assets and profiles live at run time; overridable by TTVLA_ASSETS / TTVLA_DEPLOY.
set(TTVLA_SOURCE_ASSETS_DIR "${CMAKE_SOURCE_DIR}/assets")
set(TTVLA_SOURCE_DEPLOY_DIR "${CMAKE_SOURCE_DIR}/deploy")

add_subdirectory(idl)
add_subdirectory(common)
add_subdirectory(sim)
foreach(core policy learner progress)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${core}/CMakeLists.txt)
    add_subdirectory(${core})
  endif()
endforeach()
add_subdirectory(openpi)
add_subdirectory(tools)
add_subdirectory(services)
add_subdirectory(orchestrator)
add_subdirectory(cli)

# Fuzz targets (tests/fuzz, scripts/fuzz.sh): clang with -fsanitize=fuzzer-no-link on everything.
option(TTVLA_FUZZ "build the libFuzzer targets of tests/fuzz (clang)" OFF)
if(TTVLA_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "TTVLA_FUZZ needs clang (scripts/fuzz.sh configures it)")
endif()

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)
endif()
