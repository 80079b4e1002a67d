# kerb_agents: the Actor-Critic-Risk networks (MLP, Gaussian policy, value and risk critics), the
# observation normalizer, Adam, checkpoints, GAE and the synchronized parallel car-learners on a
# thread pool. Dependency direction sim <- agents.
find_package(Threads REQUIRED)
file(GLOB KERB_AGENTS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_agents ${KERB_AGENTS_SOURCES})
add_library(kerb::agents ALIAS kerb_agents)
target_include_directories(kerb_agents PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_agents PUBLIC kerb_sim Eigen3::Eigen Threads::Threads PRIVATE $<BUILD_INTERFACE:kerb_warnings> $<BUILD_INTERFACE:kerb_fastmath>)
# The ELU loop vectorizes only when the compiler may evaluate min/max without caring about
# floating-point traps (kerb never enables them).
set_source_files_properties(src/mlp.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
