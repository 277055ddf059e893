#pragma once
// A particle set as a structure of arrays, in the reference configuration.
//
// On disk and here, positions are millimetres in the patient (LPS) frame of the image the set came
// from; the solver converts to SI with units::mm_to_si when it builds its own state.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps {

// A point of interest (a gold marker, a landmark) carried by the particles: its position is
// sum_k weight_k * x(particle_k) in any configuration.
struct Marker {
  std::string name;
  Vec3d position_mm{0, 0, 0};            // reference position
  std::vector<std::uint32_t> particles;  // indices into the set
  std::vector<double> weights;           // sum to 1
};

constexpr std::uint8_t kOpenSurface = 2;

struct ParticleSet {
  std::vector<double> x, y, z;  // reference positions, mm (LPS)
  std::vector<std::int64_t> id;
  std::vector<std::uint8_t> label;
  std::vector<double> volume_mm3;
  std::vector<std::uint8_t> surface;              // 1: a lattice neighbour lies outside the kept labels;
                                                  // kOpenSurface: the tissue was cut there by the scan's field
                                                  // of view and goes on beyond it (no surface load or pull)
  std::vector<float> nx, ny, nz;                  // outward unit normal (surface particles; 0 inside)
  std::vector<float> depth_mm;                    // distance below the surface
  std::vector<float> hu;                          // optional (empty or one per particle): the start CT's HU
                                                  // over the particle's cell (lungmps-voxelize --ct)
  double spacing_mm = 0;                          // lattice spacing
  Mat3d lattice_axes{1, 0, 0, 0, 1, 0, 0, 0, 1};  // columns: lattice axes in the patient frame
  // Where the anatomy is superior: +1 along +z (LPS, as the frame says), -1 along -z (a label map
  // whose z axis was found flipped by lungmps-voxelize's frame check). A scene's "top" and "bottom",
  // and the summaries' apex and base, follow it.
  double superior_z = 1;
  std::vector<Marker> markers;

  std::size_t size() const { return x.size(); }
  void resize(std::size_t n);
  // The particles keep[0], keep[1], .. in that order, every per-particle array with them (hu when
  // present); the lattice and frame as they are; no markers (their particle indices would change).
  ParticleSet subset(const std::vector<std::size_t>& keep) const;
  // f(array) for every per-particle array but the optional hu: the one list of them.
  template <class F>
  void for_each_array(F&& f) {
    f(x), f(y), f(z), f(id), f(label), f(volume_mm3), f(surface), f(nx), f(ny), f(nz), f(depth_mm);
  }
  // Appends one particle (id = its index, zero normal and depth).
  void push(double x_mm, double y_mm, double z_mm, std::uint8_t lab, double vol_mm3, bool surf);
  Vec3d position(std::size_t i) const { return {x[i], y[i], z[i]}; }
  // Throws InputError naming `source` when arrays disagree in length or hold NaN/Inf.
  void validate(const std::string& source) const;
};

// A block of nx x ny x nz particles at cell centres of spacing dl_mm, corner at the origin; the
// surface flag marks the outer layer (verification scenes, benchmarks).
ParticleSet lattice_block(int nx, int ny, int nz, double dl_mm, std::uint8_t label = 1);
// The lattice points i dl_mm (i integer) within R_dl spacings of the origin (to 1e-9 of R_dl^2, so a
// radius computed in floating point keeps the points it should); surface = a 6-neighbour missing.
ParticleSet lattice_sphere(double R_dl, double dl_mm, std::uint8_t label = 1);

}  // namespace lungmps
