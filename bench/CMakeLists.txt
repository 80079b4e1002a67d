# Google Benchmark suite. Run: build/release/bench/kerb_bench (add --benchmark_format=json for JSON).
find_package(benchmark REQUIRED)
file(GLOB KERB_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
add_executable(kerb_bench ${KERB_BENCH_SOURCES})
target_link_libraries(kerb_bench PRIVATE kerb_algorithms kerb_render benchmark::benchmark_main kerb_warnings)
target_compile_definitions(kerb_bench PRIVATE KERB_ASSETS_DIR="${KERB_ASSETS_DIR}")
