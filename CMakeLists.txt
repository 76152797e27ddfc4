cmake_minimum_required(VERSION 3.18...4.5)
project(holdsite VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # the core is linked statically into _core
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Release is -O3 -DNDEBUG (CMake's default for GCC). No -march=native: the wheel must run on
# any x86-64 machine like this one; docs/results.md records the flags the benchmark used.
set(HOLDSITE_CXX_FLAGS_DESCRIPTION "${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_RELEASE}")

option(HOLDSITE_PYTHON "Build the _core Python extension" OFF)
option(HOLDSITE_BUILD_TESTS "Build the C++ unit tests (ctest)" OFF)
option(HOLDSITE_BUILD_BENCH "Build the C++ benchmarks (installed with the wheel)" ON)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(Dependencies)

add_library(holdsite_warnings INTERFACE)
target_compile_options(holdsite_warnings INTERFACE -Wall -Wextra -Wpedantic)

add_subdirectory(lcmtypes)
add_subdirectory(src/transport)
add_subdirectory(src/vision)
add_subdirectory(src/io)
add_subdirectory(src/mf)
# The simulated cell needs ODE (libode-dev); without it the rest still builds.
if(TARGET holdsite::ode)
  add_subdirectory(sim)
else()
  message(WARNING "ODE not found (apt-get install libode-dev): the simulated cell (sim/) is not built")
endif()
add_subdirectory(src/control)
add_subdirectory(src/daemon)

if(HOLDSITE_PYTHON)
  add_subdirectory(src/python)
endif()

if(HOLDSITE_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(HOLDSITE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
