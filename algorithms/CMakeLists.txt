# kerb_algorithms: the algorithm interface, PPO, CPO, Parallel CPO, TRPO, the Lagrangian methods,
# behaviour cloning and the trainer.
# Dependency direction agents <- algorithms; nothing here knows about rendering.
file(GLOB KERB_ALGORITHMS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_algorithms ${KERB_ALGORITHMS_SOURCES})
add_library(kerb::algorithms ALIAS kerb_algorithms)
target_include_directories(kerb_algorithms PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_algorithms PUBLIC kerb_agents PRIVATE $<BUILD_INTERFACE:kerb_warnings> $<BUILD_INTERFACE:kerb_fastmath>)
