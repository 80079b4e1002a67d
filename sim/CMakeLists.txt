# kerb_sim: the world: vehicle dynamics, roads, the tasks' worlds behind the environment interface, the
# rollout of a policy on it, configuration. Knows nothing of learning, studies or rendering.
file(GLOB KERB_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_sim ${KERB_SIM_SOURCES})
add_library(kerb::sim ALIAS kerb_sim)
target_include_directories(kerb_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_sim PUBLIC Eigen3::Eigen PRIVATE fmt::fmt tomlplusplus::tomlplusplus PkgConfig::BULLET $<BUILD_INTERFACE:kerb_warnings> $<BUILD_INTERFACE:kerb_fastmath>)
target_compile_definitions(kerb_sim PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}"
                                           KERB_INSTALLED_ASSETS_DIR="${CMAKE_INSTALL_FULL_DATADIR}/kerb/assets")
