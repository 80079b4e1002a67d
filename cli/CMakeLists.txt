# The `kerb` command-line tool: the verbs in a library (tests link it), main.cpp in the executable.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM KERB_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(kerb_cli STATIC ${KERB_CLI_SOURCES})
target_include_directories(kerb_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kerb_cli PUBLIC kerb_algorithms kerb_render fmt::fmt PRIVATE kerb_warnings)
add_executable(kerb main.cpp)
target_link_libraries(kerb PRIVATE kerb_cli CLI11::CLI11 fmt::fmt kerb_warnings)
# What a run records about the build that made it (run.toml).
execute_process(COMMAND git rev-parse --short=12 HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE KERB_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT KERB_GIT_COMMIT)
  set(KERB_GIT_COMMIT "unknown")
endif()
string(TOUPPER "${CMAKE_BUILD_TYPE}" KERB_BUILD_TYPE_UPPER)
target_compile_definitions(kerb_cli PRIVATE KERB_VERSION="${PROJECT_VERSION}" KERB_GIT_COMMIT="${KERB_GIT_COMMIT}"
  KERB_COMPILER="${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}" KERB_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  KERB_CXX_FLAGS="${KERB_ARCH_FLAG} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${KERB_BUILD_TYPE_UPPER}}")
# kerb validate and kerb compare draw their figures with these scripts (KERB_SCRIPTS overrides the
# folder at run time).
target_compile_definitions(kerb_cli PRIVATE KERB_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
