#pragma once
// Which particles a load or a constraint acts on: a scene Region (labels, a box, a band below the
// label's top or above its bottom) tested against a particle set in its reference configuration.
#include <array>
#include <cstddef>

#include "particles/particle_set.hpp"
#include "solver/scene.hpp"

namespace lungmps::solver {

class RegionSelector {
 public:
  explicit RegionSelector(const ParticleSet& ps);
  // Particle i lies in region g. "Top" and "bottom" are the anatomy's (the superior coordinate
  // h = superior_z z), not the axis sign.
  bool contains(const Region& g, std::size_t i) const;
  const ParticleSet& particles() const { return ps_; }

 private:
  const ParticleSet& ps_;
  std::array<double, 256> hmin_, hmax_;  // superior extent of each label (mm)
  double sup_ = 1;
};

}  // namespace lungmps::solver
