cmake_minimum_required(VERSION 3.25)
project(kerb VERSION 0.1.0 DESCRIPTION "Safe reinforcement learning testbed for autonomous driving" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Warnings for every target of ours; -Werror is opt-in so a newer compiler never breaks a user's build.
option(KERB_WERROR "Treat warnings as errors" OFF)
add_library(kerb_warnings INTERFACE)
target_compile_options(kerb_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
                                                $<$<BOOL:${KERB_WERROR}>:-Werror>)
# errno is never read: let sqrt and friends inline.
add_library(kerb_fastmath INTERFACE)
target_compile_options(kerb_fastmath INTERFACE -fno-math-errno)

# Every dependency comes from Debian's packages (see install-deps.sh, the one list).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)

# Where the shipped data lives; the KERB_ASSETS environment variable overrides it at run time.
set(KERB_ASSETS_DIR "${PROJECT_SOURCE_DIR}/assets" CACHE PATH "Directory of kerb's shipped assets")

# One library target per folder; dependency direction sim <- agents <- algorithms, render reads sim.
add_subdirectory(sim)
add_subdirectory(agents)
add_subdirectory(algorithms)
add_subdirectory(render)
add_subdirectory(cli)

if(PROJECT_IS_TOP_LEVEL)
  include(CTest)
  if(BUILD_TESTING)
    add_subdirectory(tests)
  endif()
  option(KERB_BUILD_BENCH "Build the Google Benchmark suite" ON)
  if(KERB_BUILD_BENCH)
    add_subdirectory(bench)
  endif()
endif()
