# kerb_studies: what kerb measures on the world, a layer above it: the evaluation of a policy on each
# task, the intersection's optimum over a class of open-loop plans and the fidelity study of the
# bicycle model against the Bullet car. Dependency direction sim <- studies <- tasks.
file(GLOB KERB_STUDIES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_studies ${KERB_STUDIES_SOURCES})
add_library(kerb::studies ALIAS kerb_studies)
target_include_directories(kerb_studies PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_studies PUBLIC kerb_sim PRIVATE fmt::fmt $<BUILD_INTERFACE:kerb_warnings> $<BUILD_INTERFACE:kerb_fastmath>)
