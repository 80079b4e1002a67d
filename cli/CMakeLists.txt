# The `kerb` command-line tool.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(kerb ${KERB_CLI_SOURCES})
target_link_libraries(kerb PRIVATE kerb_sim CLI11::CLI11 fmt::fmt kerb_warnings)
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
