# The `kerb` command-line tool: the verbs in a library (tests link it), main.cpp in the executable.
file(GLOB KERB_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM KERB_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(kerb_cli STATIC ${KERB_CLI_SOURCES})
target_include_directories(kerb_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kerb_cli PUBLIC kerb_algorithms kerb_studies kerb_tasks kerb_training kerb_mpi fmt::fmt CLI11::CLI11
                                PRIVATE ${CMAKE_DL_LIBS} kerb_warnings)
# The renderers are a module the CLI opens when it draws (render_module.hpp): kerb_cli sees their
# headers but does not link them, so that a command that does not render never loads OpenCV, FFmpeg
# and Mesa. Built beside the executable, installed into <libdir>/kerb.
target_include_directories(kerb_cli PUBLIC $<TARGET_PROPERTY:kerb_render,INTERFACE_INCLUDE_DIRECTORIES>)
file(RELATIVE_PATH KERB_RENDER_MODULE_FROM_BIN /prefix/${CMAKE_INSTALL_BINDIR} /prefix/${CMAKE_INSTALL_LIBDIR}/kerb)
target_compile_definitions(kerb_cli PRIVATE KERB_RENDER_MODULE_FROM_BIN="${KERB_RENDER_MODULE_FROM_BIN}")
add_library(kerb_render_module MODULE render_module/entry.cpp)
target_include_directories(kerb_render_module PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# The module's copies of kerb's static libraries stay its own (hidden from the executable and from
# other modules); only kerb_render_module() is exported.
target_link_libraries(kerb_render_module PRIVATE kerb_render kerb_warnings)
target_link_options(kerb_render_module PRIVATE -Wl,--exclude-libs,ALL -Wl,--no-undefined)
set_target_properties(kerb_render_module PROPERTIES PREFIX "" OUTPUT_NAME kerb-render
                                                    LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
                                                    CXX_VISIBILITY_PRESET hidden)
add_executable(kerb main.cpp)
target_link_libraries(kerb PRIVATE kerb_cli CLI11::CLI11 fmt::fmt kerb_warnings)
add_dependencies(kerb kerb_render_module)  # building kerb builds what it renders with
# kerb validate and kerb compare draw their figures with these scripts (KERB_SCRIPTS overrides the
# folder at run time).
target_compile_definitions(kerb_cli PRIVATE KERB_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
set_target_properties(kerb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
