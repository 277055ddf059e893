# A program outside the tree that builds on the installed lungmps (find_package), for the install test.
cmake_minimum_required(VERSION 3.18)
project(lungmps_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(lungmps 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE lungmps::solver)
target_compile_definitions(consumer PRIVATE LUNGMPS_SCENES="${LUNGMPS_SCENES_DIR}")
