cmake_minimum_required(VERSION 3.25)
project(kerb VERSION 0.1.0 DESCRIPTION "Safe reinforcement learning testbed for autonomous driving" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The libraries are linked into the Python module (a shared object) as well as the executables.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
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

# Instruction set. Eigen's matrix products, the bulk of a training update, run about 2.5x faster with
# AVX2 + FMA than with the x86-64 baseline (SSE2). "auto" builds for x86-64-v3 when the building CPU
# has it and for the baseline otherwise; the binary then runs on CPUs like the one that built it.
# Results are bit-identical within one build; FMA changes the last bits between builds.
set(KERB_ARCH "auto" CACHE STRING "Target instruction set: auto, x86-64 (portable), x86-64-v3 (AVX2+FMA)")
set_property(CACHE KERB_ARCH PROPERTY STRINGS auto x86-64 x86-64-v3)
set(KERB_ARCH_RESOLVED "${KERB_ARCH}")
if(KERB_ARCH STREQUAL "auto")
  set(KERB_ARCH_RESOLVED "")
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND NOT CMAKE_CROSSCOMPILING)
    include(CheckCXXSourceRuns)
    check_cxx_source_runs("int main() { __builtin_cpu_init(); return __builtin_cpu_supports(\"x86-64-v3\") ? 0 : 1; }"
                          KERB_HOST_HAS_X86_64_V3)
    if(KERB_HOST_HAS_X86_64_V3)
      set(KERB_ARCH_RESOLVED "x86-64-v3")
    endif()
  endif()
elseif(NOT KERB_ARCH MATCHES "^(x86-64|x86-64-v3)$")
  message(FATAL_ERROR "KERB_ARCH must be auto, x86-64 or x86-64-v3, got '${KERB_ARCH}'")
endif()
if(KERB_ARCH_RESOLVED)
  # Every target, Eigen's inlined kernels included, must agree on it.
  add_compile_options(-march=${KERB_ARCH_RESOLVED})
  # GCC 12 misreads Eigen's 256-bit loads from fixed-size 2-vectors as out of bounds
  # (-Warray-bounds false positives inside avxintrin.h); the warning stays on for other compilers.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(kerb_warnings INTERFACE -Wno-array-bounds)
  endif()
  set(KERB_ARCH_FLAG "-march=${KERB_ARCH_RESOLVED}")
else()
  set(KERB_ARCH_FLAG "")
endif()
if(KERB_ARCH_RESOLVED)
  message(STATUS "kerb: instruction set ${KERB_ARCH_RESOLVED} (KERB_ARCH=${KERB_ARCH})")
else()
  message(STATUS "kerb: instruction set: the compiler's default (KERB_ARCH=${KERB_ARCH})")
endif()

include(GNUInstallDirs)  # where `cmake --install` puts headers, libraries, the CLI and the assets

# Every dependency comes from Debian's packages (see install-deps.sh, the one list).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
# Debian's libbullet-dev is the single-precision build (bullet.pc); never mix it with bullet-float64.
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet)

# Where the shipped data lives; the KERB_ASSETS environment variable overrides it at run time.
set(KERB_ASSETS_DIR "${PROJECT_SOURCE_DIR}/assets" CACHE PATH "Directory of kerb's shipped assets")

# One library target per folder; dependency direction sim <- agents <- algorithms, sim <- studies (the
# evaluations, the optimum search, the fidelity study) <- tasks (the tasks loaded from presets),
# algorithms and tasks <- training (a run and its folder), render reads sim and tasks; the CLI is on top
# of all, the Python module on top of training.
add_subdirectory(sim)
add_subdirectory(agents)
add_subdirectory(algorithms)
add_subdirectory(studies)
add_subdirectory(tasks)
# The fuzzing build (preset "fuzz", clang): the libraries and the loaders' libFuzzer harnesses only.
option(KERB_FUZZ "Build only the libraries and the libFuzzer harnesses of tests/fuzz (clang)" OFF)
if(KERB_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()
add_subdirectory(training)
add_subdirectory(render)
add_subdirectory(mpi)
add_subdirectory(cli)
option(KERB_PYTHON "Build the Python module (import kerb)" ON)
if(KERB_PYTHON)
  add_subdirectory(python)
endif()

# `cmake --install`: the libraries as kerb::sim, kerb::agents, ... for find_package(kerb), the CLI, the
# assets and the Python package (cmake/install.cmake).
include(cmake/install.cmake)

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
