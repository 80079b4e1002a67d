# kerb_training: a training run and its folder (config.toml, run.toml, progress.csv, iterations.csv,
# checkpoints/, the INCOMPLETE marker, resuming, the folder lock), as `kerb train` and the Python
# module's kerb.train run it. Above algorithms and tasks, below the CLI and the Python module; it never
# renders (the CLI hands it a callback that does).
file(GLOB KERB_TRAINING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_training ${KERB_TRAINING_SOURCES})
add_library(kerb::training ALIAS kerb_training)
target_include_directories(kerb_training PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kerb_training PUBLIC kerb_algorithms kerb_tasks PRIVATE fmt::fmt $<BUILD_INTERFACE:kerb_warnings>)
# What a run records about the build that made it (run.toml, kerb compare's report). The commit is read
# at every build, not at configure time, so that a later commit in the same build folder is not
# misreported.
add_custom_target(kerb_git_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/git_commit.hpp
          -P ${PROJECT_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/git_commit.hpp
  COMMENT "Reading the git commit")
add_dependencies(kerb_training kerb_git_commit)
target_include_directories(kerb_training PRIVATE $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}>)
string(TOUPPER "${CMAKE_BUILD_TYPE}" KERB_BUILD_TYPE_UPPER)
target_compile_definitions(kerb_training PRIVATE KERB_VERSION="${PROJECT_VERSION}"
  KERB_COMPILER="${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}" KERB_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  KERB_CXX_FLAGS="${KERB_ARCH_FLAG} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${KERB_BUILD_TYPE_UPPER}}")
