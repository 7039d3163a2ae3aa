cmake_minimum_required(VERSION 3.25)
project(vlic VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(VLIC_BUILD_TESTS "Build the tests" ON)
option(VLIC_BUILD_BENCH "Build the benchmarks" ON)
option(VLIC_WITH_SANITIZERS "Build with address and undefined-behaviour sanitizers" OFF)
option(VLIC_WERROR "Treat compiler warnings as errors (CI turns it on)" OFF)
set(VLIC_FLOW_FLAGS "" CACHE STRING
    "Compile flags for the flow module after the build type's (scripts/sanitize.sh: -O1 in its -O0 build)")
option(VLIC_BUILD_FUZZ "Build only the libFuzzer targets (tests/fuzz) and the libraries they use, instrumented" OFF)
if(VLIC_BUILD_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "VLIC_BUILD_FUZZ needs clang for libFuzzer, not ${CMAKE_CXX_COMPILER_ID}: configure a fresh "
                      "build folder with CC=clang CXX=clang++ (scripts/fuzz.sh does)")
endif()
# The libFuzzer targets (tests/fuzz) are built in the fuzz tree, and beside everything else
# in a sanitizer build with clang (scripts/sanitize.sh), whose fuzz_smoke test runs them:
# one instrumented build for both instead of two. That adds libFuzzer's coverage
# instrumentation to every module and needs its runtime (libclang-rt-14-dev) to link.
option(VLIC_SANITIZER_FUZZ "In a clang build with VLIC_WITH_SANITIZERS, build the libFuzzer targets and fuzz_smoke too"
       ON)
set(VLIC_FUZZ_TARGETS OFF)
if(VLIC_BUILD_FUZZ OR (VLIC_WITH_SANITIZERS AND VLIC_SANITIZER_FUZZ AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang"))
  set(VLIC_FUZZ_TARGETS ON)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# Debian's FindOpenVDB.cmake lives here; it defines TBB::tbb itself, so TBB's own
# config must be found first.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(TBB CONFIG REQUIRED)
find_package(OpenVDB REQUIRED)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
find_package(glm CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(meshoptimizer CONFIG REQUIRED)
find_package(assimp CONFIG REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
# OpenImageIO's CMake config names a missing /usr/include/opencv4 on Debian 12.
find_package(PkgConfig REQUIRED)
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)

include(cmake/VlicTargets.cmake)

# The fuzz tree holds the parsers' libraries and their fuzz targets, nothing else: no
# renderer, server, clients, tests or benchmarks to build with the fuzzer's instrumentation.
if(VLIC_BUILD_FUZZ)
  add_subdirectory(flow)
  add_subdirectory(scene)
  add_subdirectory(protocol)
  add_subdirectory(tests/fuzz)
  vlic_every_program_needs_the_reader()
  return()
endif()

add_subdirectory(flow)
add_subdirectory(scene)
add_subdirectory(renderer)
add_subdirectory(protocol)
add_subdirectory(frame)
add_subdirectory(server)
add_subdirectory(client-cli)
add_subdirectory(client-web)

if(VLIC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VLIC_BUILD_BENCH)
  add_subdirectory(bench)
endif()
vlic_every_program_needs_the_reader()
