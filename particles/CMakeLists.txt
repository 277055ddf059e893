# Base layer: frames and units, errors, validated configuration, particle sets, voxelizer,
# neighbour search. No ITK, no VTK.
add_library(lungmps_particles STATIC
  config.cpp
  particle_set.cpp
  lattice_sites.cpp
  neighbours.cpp
  voxelize.cpp
  interpolate.cpp
  vtk_xml_check.cpp
)
target_include_directories(lungmps_particles PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:include/lungmps>)
target_link_libraries(lungmps_particles PUBLIC nlohmann_json::nlohmann_json Eigen3::Eigen OpenMP::OpenMP_CXX
                      PRIVATE lungmps_warnings)

# The .vtu reader and writer: VTK stays in this one translation unit (an I/O edge).
find_package(VTK 9.1 REQUIRED COMPONENTS CommonCore CommonDataModel IOXML)
add_library(lungmps_particles_io STATIC vtu_io.cpp)
target_link_libraries(lungmps_particles_io PUBLIC lungmps_particles PRIVATE ${VTK_LIBRARIES} lungmps_warnings)
