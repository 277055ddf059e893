# The MPS solid solver: Eigen and particles/ only (no ITK, no VTK), so its tests build fast.
add_library(lungmps_solver STATIC
  model.cpp
  mps_song.cpp
  tl_corrected.cpp
  viscosity.cpp
  scene.cpp
  registry.cpp
  simulation.cpp
  threads.cpp
)
target_include_directories(lungmps_solver PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:include/lungmps>)
target_link_libraries(lungmps_solver PUBLIC lungmps_particles Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE lungmps_warnings)
# -fno-math-errno: sqrt may then be a vector instruction (nothing here reads errno).
target_compile_options(lungmps_solver PRIVATE $<$<CONFIG:Release>:-O3> -fno-math-errno)

# The verification cases (spec section 7) for the validation tests and lungmps-study, apart from the
# solver so that the stage binaries do not build them.
add_library(lungmps_verification STATIC verification.cpp)
target_link_libraries(lungmps_verification PUBLIC lungmps_solver PRIVATE lungmps_warnings)
target_compile_options(lungmps_verification PRIVATE $<$<CONFIG:Release>:-O3>)
