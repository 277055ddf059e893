# make bench: figures, not timed tests.
add_executable(lungmps-bench solver_bench.cpp)
target_link_libraries(lungmps-bench PRIVATE lungmps_solver lungmps_particles_io lungmps_warnings)
target_include_directories(lungmps-bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(lungmps-bench PRIVATE LUNGMPS_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
