# kerb_tasks: every task kerb knows, loaded from a preset (spec, environments, controllers,
# evaluation). Above the world (sim) and its studies, below the CLI, the Python module and the
# renderers' task layer.
file(GLOB KERB_TASKS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_tasks ${KERB_TASKS_SOURCES})
add_library(kerb::tasks ALIAS kerb_tasks)
target_include_directories(kerb_tasks PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_tasks PUBLIC kerb_sim PRIVATE kerb_studies $<BUILD_INTERFACE:kerb_warnings>)
