# The `kerb` command-line tool: the verbs in a library (tests link it), main.cpp in the executable.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM KERB_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(kerb_cli STATIC ${KERB_CLI_SOURCES})
target_include_directories(kerb_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kerb_cli PUBLIC kerb_algorithms kerb_studies kerb_tasks kerb_training kerb_render kerb_mpi fmt::fmt CLI11::CLI11 PRIVATE kerb_warnings)
add_executable(kerb main.cpp)
target_link_libraries(kerb PRIVATE kerb_cli CLI11::CLI11 fmt::fmt kerb_warnings)
# kerb validate and kerb compare draw their figures with these scripts (KERB_SCRIPTS overrides the
# folder at run time).
target_compile_definitions(kerb_cli PRIVATE KERB_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
