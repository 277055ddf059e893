# The MPS solid solver: Eigen and particles/ only (no ITK, no VTK), so its tests build fast.
add_library(lungmps_solver STATIC
  model.cpp
  mps_song.cpp
  tl_corrected.cpp
  tl_corrected_setup.cpp
  viscosity.cpp
  scene.cpp
  registry.cpp
  region.cpp
  simulation.cpp
  timestep.cpp
  stability.cpp
  checkpoint.cpp
  threads.cpp
  loads/nodal_load.cpp
  loads/surface_radial.cpp
  loads/bottom_pressure.cpp
  loads/surface_traction.cpp
  loads/body_force.cpp
  loads/target_surface.cpp
  loads/target_surface_build.cpp
  loads/gradient_field.cpp
  constraints/fixed.cpp
  constraints/rib_cage.cpp
  constraints/prescribed_displacement.cpp
  constraints/centroid_path.cpp
  constraints/compression_limit.cpp
  constraints/mirror_clamp.cpp
  integrators/symplectic.cpp
  integrators/semi_implicit.cpp
  integrators/rk4.cpp
  integrators/relax.cpp
  initial/velocity.cpp
  initial/rigid_rotation.cpp
  initial/bending_mode.cpp
  growth/growth.cpp
)
target_include_directories(lungmps_solver PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:include/lungmps>)
target_link_libraries(lungmps_solver PUBLIC lungmps_particles Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE lungmps_warnings)
# -fno-math-errno: sqrt may then be a vector instruction (nothing here reads errno).
target_compile_options(lungmps_solver PRIVATE $<$<CONFIG:Release>:-O3> -fno-math-errno)

# The verification cases (spec section 7) for the validation tests and lungmps-study, apart from the
# solver so that the stage binaries do not build them.
add_library(lungmps_verification STATIC verification.cpp verification_fe.cpp)
target_link_libraries(lungmps_verification PUBLIC lungmps_solver PRIVATE lungmps_warnings)
target_compile_options(lungmps_verification PRIVATE $<$<CONFIG:Release>:-O3>)
