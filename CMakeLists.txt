cmake_minimum_required(VERSION 3.18)
# C is enabled because ITK 5.2's HDF5 module needs it.
project(lungmps VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(LUNGMPS_DEVELOPER "Treat warnings as errors" OFF)
option(LUNGMPS_BUILD_TESTS "Build the tests" ON)
option(LUNGMPS_FUZZ "Build the libFuzzer targets (clang; make fuzz)" OFF)
set(LUNGMPS_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the shared public CT data (tests that need it skip when it is absent)")

add_library(lungmps_warnings INTERFACE)
target_compile_options(lungmps_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter
                       $<$<BOOL:${LUNGMPS_DEVELOPER}>:-Werror>)

if(LUNGMPS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LUNGMPS_FUZZ needs clang (CC=clang CXX=clang++); make fuzz sets it up")
  endif()
  # Coverage for libFuzzer and the sanitizers on every translation unit of ours.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(LUNGMPS_FUZZING)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.9 REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)

# Version string compiled into every stage (--version, logs, summaries).
configure_file(pipeline/stage/version.hpp.in ${PROJECT_BINARY_DIR}/generated/lungmps_version.hpp @ONLY)

add_subdirectory(particles)   # base layer: frames, units, errors, particle sets, neighbour search
# solver: Eigen + particles only
add_subdirectory(solver)
add_subdirectory(segmentation) # ITK only here (and thin image I/O)
add_subdirectory(pipeline)    # shared CLI/params/log/atomic output, VTK I/O, stage mains
# The stage binaries of the workflow as one goal, so that make builds them in parallel
# (make demo / make run on a fresh clone build these only).
add_custom_target(stages)
add_dependencies(stages lungmps-phases lungmps-segment lungmps-align lungmps-predict lungmps-register lungmps-voxelize lungmps-simulate lungmps-compare)

# cmake --install (make install PREFIX=...): the stage binaries, the shipped scenes, and the
# particles and solver libraries with their headers and a package config (find_package(lungmps):
# lungmps::particles, lungmps::solver).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set_target_properties(lungmps_particles PROPERTIES EXPORT_NAME particles)
set_target_properties(lungmps_solver PROPERTIES EXPORT_NAME solver)
set_target_properties(lungmps_warnings PROPERTIES EXPORT_NAME warnings)
install(TARGETS lungmps-phantom lungmps-phases lungmps-segment lungmps-register lungmps-voxelize lungmps-simulate lungmps-compare lungmps-study
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS lungmps_particles lungmps_solver lungmps_warnings EXPORT lungmpsTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY particles solver DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/lungmps FILES_MATCHING PATTERN "*.hpp")
set(LUNGMPS_SCENES_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/lungmps/scenes)
install(DIRECTORY ${PROJECT_BINARY_DIR}/man/man1 DESTINATION ${CMAKE_INSTALL_MANDIR} FILES_MATCHING PATTERN "lungmps-*.1")
install(DIRECTORY pipeline/scenes/ DESTINATION ${LUNGMPS_SCENES_INSTALL_DIR} FILES_MATCHING PATTERN "*.json")
install(EXPORT lungmpsTargets NAMESPACE lungmps:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/lungmps)
configure_package_config_file(cmake/lungmpsConfig.cmake.in ${PROJECT_BINARY_DIR}/lungmpsConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/lungmps PATH_VARS LUNGMPS_SCENES_INSTALL_DIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/lungmpsConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/lungmpsConfig.cmake ${PROJECT_BINARY_DIR}/lungmpsConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/lungmps)

if(LUNGMPS_BUILD_TESTS OR LUNGMPS_FUZZ)
  add_subdirectory(tests/fuzz)  # the fuzz entries (unit_fuzz_tests, make fuzz)
endif()
if(LUNGMPS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
add_subdirectory(bench)
