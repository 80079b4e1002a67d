# An outside project built against an installed kerb (tests/install/install_test.sh).
cmake_minimum_required(VERSION 3.25)
project(kerb_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(kerb 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE kerb::tasks kerb::algorithms kerb::studies kerb::training)
