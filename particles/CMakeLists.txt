# Base layer: frames and units, errors, validated configuration, particle sets, neighbour search.
# No ITK, no VTK.
add_library(lungmps_particles STATIC
  config.cpp
)
target_include_directories(lungmps_particles PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lungmps_particles PUBLIC nlohmann_json::nlohmann_json Eigen3::Eigen OpenMP::OpenMP_CXX
                      PRIVATE lungmps_warnings)
