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

# Numeric code is built with optimisation and a portable SIMD level (AVX2+FMA, x86-64-v3).
# TTVLA_SIMD=native|x86-64-v3|x86-64 lets a user trade portability for speed; `ttvla bench`
# reports what the choice buys.
set(TTVLA_SIMD "x86-64-v3" CACHE STRING "SIMD level passed to -march (x86-64, x86-64-v3, native)")
# The flags apply to every target, not only the numeric ones: Eigen's fixed-size types change
# alignment (16 vs 32 bytes) with the SIMD level, so a struct holding one (Env, Camera, ...) would
# have a different layout in a translation unit built without them (an ODR/ABI break).
set(TTVLA_NUMERIC_FLAGS -O3 -march=${TTVLA_SIMD})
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
foreach(core policy learner)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${core}/CMakeLists.txt)
    add_subdirectory(${core})
  endif()
endforeach()
add_subdirectory(tools)
add_subdirectory(services)
add_subdirectory(cli)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)
endif()
