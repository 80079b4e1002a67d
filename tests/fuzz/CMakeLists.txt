# libFuzzer harnesses of the loaders (the "fuzz" preset: clang, AddressSanitizer and
# UndefinedBehaviorSanitizer on every library). tests/fuzz/run.sh runs each on its seed corpus.
foreach(name config road layout checkpoint)
  add_executable(kerb_fuzz_${name} ${name}_fuzz.cpp)
  target_link_libraries(kerb_fuzz_${name} PRIVATE kerb_algorithms kerb_warnings)
  target_compile_options(kerb_fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(kerb_fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
# The checkpoint fuzzer's seed is written by the code under test, so it follows the format.
add_executable(kerb_fuzz_seed_checkpoint seed_checkpoint.cpp)
target_link_libraries(kerb_fuzz_seed_checkpoint PRIVATE kerb_agents kerb_warnings)
