# The `kerb` command-line tool.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(kerb ${KERB_CLI_SOURCES})
target_link_libraries(kerb PRIVATE kerb_algorithms kerb_render CLI11::CLI11 fmt::fmt kerb_warnings)
# What a run records about the build that made it (run.toml).
execute_process(COMMAND git rev-parse --short=12 HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE KERB_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT KERB_GIT_COMMIT)
  set(KERB_GIT_COMMIT "unknown")
endif()
string(TOUPPER "${CMAKE_BUILD_TYPE}" KERB_BUILD_TYPE_UPPER)
target_compile_definitions(kerb PRIVATE KERB_VERSION="${PROJECT_VERSION}" KERB_GIT_COMMIT="${KERB_GIT_COMMIT}"
  KERB_COMPILER="${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}" KERB_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  KERB_CXX_FLAGS="${KERB_ARCH_FLAG} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${KERB_BUILD_TYPE_UPPER}}")
# kerb validate draws its figures with this script (KERB_SCRIPTS overrides the folder at run time).
target_compile_definitions(kerb PRIVATE KERB_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
