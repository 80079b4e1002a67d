# The `kerb` command-line tool: the verbs in a library (tests link it), main.cpp in the executable.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM KERB_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(kerb_cli STATIC ${KERB_CLI_SOURCES})
target_include_directories(kerb_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kerb_cli PUBLIC kerb_algorithms kerb_tasks kerb_render fmt::fmt CLI11::CLI11 PRIVATE kerb_warnings)
add_executable(kerb main.cpp)
target_link_libraries(kerb PRIVATE kerb_cli CLI11::CLI11 fmt::fmt kerb_warnings)
# What a run records about the build that made it (run.toml). The commit is read at every build,
# not at configure time, so that a later commit in the same build folder is not misreported.
add_custom_target(kerb_git_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/git_commit.hpp
          -P ${PROJECT_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/git_commit.hpp
  COMMENT "Reading the git commit")
add_dependencies(kerb_cli kerb_git_commit)
target_include_directories(kerb_cli PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
string(TOUPPER "${CMAKE_BUILD_TYPE}" KERB_BUILD_TYPE_UPPER)
target_compile_definitions(kerb_cli PRIVATE KERB_VERSION="${PROJECT_VERSION}"
  KERB_COMPILER="${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}" KERB_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  KERB_CXX_FLAGS="${KERB_ARCH_FLAG} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${KERB_BUILD_TYPE_UPPER}}")
# kerb validate and kerb compare draw their figures with these scripts (KERB_SCRIPTS overrides the
# folder at run time).
target_compile_definitions(kerb_cli PRIVATE KERB_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
