# Tests mirror the source folders: tests/sim/*_test.cpp test kerb_sim, and so on.
find_package(GTest REQUIRED)
include(GoogleTest)

# The allocation counter (tests/support) interposes malloc in the test binaries.
add_library(kerb_test_support STATIC support/alloc_counter.cpp)
target_include_directories(kerb_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

file(GLOB KERB_SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cpp)
add_executable(kerb_sim_tests ${KERB_SIM_TESTS})
target_link_libraries(kerb_sim_tests PRIVATE kerb_sim kerb_test_support GTest::gtest_main GTest::gmock fmt::fmt kerb_warnings)
target_compile_definitions(kerb_sim_tests PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}"
                                                  KERB_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
gtest_discover_tests(kerb_sim_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_AGENTS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/agents/*_test.cpp)
add_executable(kerb_agents_tests ${KERB_AGENTS_TESTS})
target_link_libraries(kerb_agents_tests PRIVATE kerb_agents kerb_test_support GTest::gtest_main GTest::gmock kerb_warnings)
target_compile_definitions(kerb_agents_tests PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}")
gtest_discover_tests(kerb_agents_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_ALGORITHMS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/algorithms/*_test.cpp)
add_executable(kerb_algorithms_tests ${KERB_ALGORITHMS_TESTS})
target_link_libraries(kerb_algorithms_tests PRIVATE kerb_algorithms kerb_studies kerb_test_support GTest::gtest_main
                                                    GTest::gmock kerb_warnings)
gtest_discover_tests(kerb_algorithms_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_STUDIES_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/studies/*_test.cpp)
add_executable(kerb_studies_tests ${KERB_STUDIES_TESTS})
target_link_libraries(kerb_studies_tests PRIVATE kerb_studies GTest::gtest_main GTest::gmock fmt::fmt kerb_warnings)
gtest_discover_tests(kerb_studies_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_TASKS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tasks/*_test.cpp)
add_executable(kerb_tasks_tests ${KERB_TASKS_TESTS})
target_link_libraries(kerb_tasks_tests PRIVATE kerb_tasks GTest::gtest_main GTest::gmock kerb_warnings)
target_compile_definitions(kerb_tasks_tests PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}")
gtest_discover_tests(kerb_tasks_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_TRAINING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/training/*_test.cpp)
add_executable(kerb_training_tests ${KERB_TRAINING_TESTS})
target_link_libraries(kerb_training_tests PRIVATE kerb_training GTest::gtest_main GTest::gmock kerb_warnings)
gtest_discover_tests(kerb_training_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_RENDER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/render/*_test.cpp)
add_executable(kerb_render_tests ${KERB_RENDER_TESTS})
target_link_libraries(kerb_render_tests PRIVATE kerb_render kerb_studies GTest::gtest_main GTest::gmock kerb_warnings)
target_compile_definitions(kerb_render_tests PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}")
gtest_discover_tests(kerb_render_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

file(GLOB KERB_CLI_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*_test.cpp)
add_executable(kerb_cli_tests ${KERB_CLI_TESTS})
target_link_libraries(kerb_cli_tests PRIVATE kerb_cli GTest::gtest_main GTest::gmock kerb_warnings)
gtest_discover_tests(kerb_cli_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

# The CLI end to end: the main job's command runs and prints its metrics; bad input exits 2 with
# a message naming the key or file (tests/cli/cli_test.sh checks exit codes and output).
add_test(NAME cli.eval COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/cli_test.sh $<TARGET_FILE:kerb>)
# kerb train --resume: runs killed (SIGKILL) or stopped (SIGINT) and resumed end byte-identical to the
# same runs without a break (tests/cli/resume_test.sh).
add_test(NAME cli.resume COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/resume_test.sh $<TARGET_FILE:kerb>)
# Every kerb command line in README.md and docs/ names real options of its verb, and those written
# to be copied (build/release/kerb ...) parse (tests/cli/docs_commands_test.py).
add_test(NAME cli.docs_commands COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/cli/docs_commands_test.py
                                        $<TARGET_FILE:kerb> ${PROJECT_SOURCE_DIR})
# docs/config.md is what `kerb keys` prints (regenerate it with build/release/kerb keys > docs/config.md).
add_test(NAME cli.keys_doc COMMAND bash -c "diff -u ${PROJECT_SOURCE_DIR}/docs/config.md <($<TARGET_FILE:kerb> keys)")
# scripts/: the fidelity figures tell a circle the Bullet car did not hold apart from the curve.
add_test(NAME scripts.plot_validation COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/plot_validation_test.py)
# cmake/git_commit.cmake: outside a git checkout run.toml's git_commit says why it has none.
add_test(NAME cmake.git_commit_outside_a_checkout
         COMMAND bash -c "d=$(mktemp -d) && ${CMAKE_COMMAND} -DSOURCE=$d -DOUT=$d/g.hpp -P ${PROJECT_SOURCE_DIR}/cmake/git_commit.cmake && grep -q 'KERB_GIT_COMMIT \"unknown (not built in a git checkout)\"' $d/g.hpp; rc=$?; rm -rf $d; exit $rc")
# The Python module (import kerb) from the build tree: tests/python with Debian's pytest.
if(TARGET kerb_python)
  add_test(NAME python.pytest COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python.pytest PROPERTIES ENVIRONMENT
                       "PYTHONPATH=${CMAKE_BINARY_DIR}/python;KERB_ASSETS=${KERB_ASSETS_DIR};KERB_BIN=$<TARGET_FILE:kerb>")
endif()
# cmake --install into a fresh prefix and an outside project built with find_package(kerb) against it.
# The outside project is compiled and linked with this build's flags (the sanitizers' under asan).
add_test(NAME cmake.install COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/install_test.sh ${CMAKE_BINARY_DIR}
                                    "${CMAKE_CXX_FLAGS}" "${CMAKE_EXE_LINKER_FLAGS}")
# kerb compare and kerb train over MPI ranks on localhost (tests/mpi): the same comparison and the same
# run, to the bit, as without MPI; interruptions resumed over other numbers of ranks; errors on one rank.
add_test(NAME mpi.compare COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/compare_test.sh $<TARGET_FILE:kerb>)
add_test(NAME mpi.train COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/train_test.sh $<TARGET_FILE:kerb>)
# kerb compare's report.html in headless Chromium: its table is summary.md's, its figures and video
# load, its screenshot is not blank (tests/cli/report_test.sh; fails when chromium is missing).
add_test(NAME cli.report COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/report_test.sh $<TARGET_FILE:kerb>)
