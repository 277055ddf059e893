#pragma once
// A displacement field carried by particles, evaluated anywhere in the reference configuration by
// moving least squares with a linear basis (exact for affine fields) over the particles within
// 2 lattice spacings, weight (1 - (d/r)^2)^2. Used to move surfaces, landmarks and label maps.
// The field keeps its own copy of the particles' positions and displacements, sorted by cell (a
// lookup reads them in order; nothing refers to the ParticleSet it was built from).
#include <cstdint>
#include <vector>

#include "particles/grid.hpp"
#include "particles/particle_set.hpp"

namespace lungmps {

class DisplacementField {
 public:
  // u: displacement (mm) per particle of `ref`, interleaved x,y,z.
  DisplacementField(const ParticleSet& ref, std::vector<double> u_mm);
  // false when no particle lies within the support (the point is outside the particle set).
  bool at(const Vec3d& p_mm, Vec3d* u_mm) const;
  // Where at() finds no particle: the weighted mean of the particles within d + r of p, d the
  // distance to the nearest particle, weight (1 - (e / (d + r))^2)^2 (a smooth extension of the
  // field's outermost values). False when no particle lies within max_mm; *nearest_mm gets d.
  bool extrapolate(const Vec3d& p_mm, double max_mm, Vec3d* u_mm, double* nearest_mm) const;
  double radius_mm() const { return r_; }

 private:
  // Particle q of cell c is start_[c] <= q < start_[c + 1]; within a cell in the order of the set.
  std::vector<double> x_, y_, z_, u_;  // u_ interleaved x,y,z, in the same (cell) order
  double r_, cell_;
  Vec3d lo_;
  long dims_[3];
  std::vector<std::uint32_t> start_;
};

}  // namespace lungmps
