#pragma once
// VTK XML unstructured grid (.vtu) files of particles: vertex cells, named point arrays, opens in
// ParaView as it is. This header is VTK-free; VTK is used in vtu_io.cpp only.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "particles/particle_set.hpp"

namespace lungmps {

// Particle set in its reference configuration: points = reference positions (mm); point arrays
// id, label, volume_mm3, surface, normal, depth_mm (and hu where the set has it); field data spacing_mm, lattice_axes, superior_z and the
// markers (marker_name, marker_position_mm, marker_offsets, marker_particle, marker_weight).
void write_particles_vtu(const std::string& path, const ParticleSet& ps);
// Reads and validates such a file; a missing array or NaN is an InputError naming file and array.
ParticleSet read_particles_vtu(const std::string& path);

// A generic point array for frames (time steps): one of the value vectors is used.
struct VtuArray {
  std::string name;
  int components = 1;
  std::vector<double> f64;
  std::vector<float> f32;
  std::vector<std::uint8_t> u8;
  std::vector<std::int64_t> i64;
};
// Points given as x,y,z arrays (mm); field data as named scalars (e.g. TimeValue).
void write_points_vtu(const std::string& path, const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& z,
                      const std::vector<VtuArray>& arrays, const std::map<std::string, double>& field = {});
// Reads the points and every numeric point array as doubles (for tests and for lungmps-compare).
struct VtuData {
  std::vector<double> x, y, z;
  std::map<std::string, std::vector<double>> arrays;  // flattened, components interleaved
  std::map<std::string, int> components;
  std::map<std::string, double> field;
};
VtuData read_points_vtu(const std::string& path);

}  // namespace lungmps
