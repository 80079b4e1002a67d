# Tests mirror the source folders: tests/sim/*_test.cpp test kerb_sim, and so on.
find_package(GTest REQUIRED)
include(GoogleTest)

# The allocation counter (tests/support) replaces global operator new for the test binaries.
add_library(kerb_test_support STATIC support/alloc_counter.cpp)
target_include_directories(kerb_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

file(GLOB KERB_SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cpp)
add_executable(kerb_sim_tests ${KERB_SIM_TESTS})
target_link_libraries(kerb_sim_tests PRIVATE kerb_sim kerb_test_support GTest::gtest_main GTest::gmock fmt::fmt kerb_warnings)
target_compile_definitions(kerb_sim_tests PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}"
                                                  KERB_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
gtest_discover_tests(kerb_sim_tests WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)

# The CLI end to end: the main job's command must run and print its metrics.
add_test(NAME cli.eval_baseline COMMAND kerb eval --controller baseline --episodes 4)
set_tests_properties(cli.eval_baseline PROPERTIES PASS_REGULAR_EXPRESSION "mean return")
