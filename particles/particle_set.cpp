#include "particles/particle_set.hpp"

#include <cmath>

#include "particles/error.hpp"

namespace lungmps {

void ParticleSet::resize(std::size_t n) {
  x.resize(n);
  y.resize(n);
  z.resize(n);
  id.resize(n);
  label.resize(n);
  volume_mm3.resize(n);
  surface.resize(n);
  nx.resize(n);
  ny.resize(n);
  nz.resize(n);
  depth_mm.resize(n);
}

void ParticleSet::validate(const std::string& source) const {
  const std::size_t n = x.size();
  if (y.size() != n || z.size() != n || id.size() != n || label.size() != n || volume_mm3.size() != n ||
      surface.size() != n || nx.size() != n || ny.size() != n || nz.size() != n || depth_mm.size() != n)
    throw InputError(source + ": particle arrays differ in length");
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(z[i]))
      throw InputError(source + ": particle " + std::to_string(i) + " (id " + std::to_string(id[i]) +
                       ") has a non-finite position");
    if (!std::isfinite(volume_mm3[i]) || volume_mm3[i] <= 0)
      throw InputError(source + ": particle " + std::to_string(i) + " has volume " + std::to_string(volume_mm3[i]) +
                       " mm^3; volumes must be positive");
    if (!std::isfinite(nx[i]) || !std::isfinite(ny[i]) || !std::isfinite(nz[i]) || !std::isfinite(depth_mm[i]))
      throw InputError(source + ": particle " + std::to_string(i) + " has a non-finite normal or depth");
  }
  for (const auto& m : markers) {
    if (m.particles.size() != m.weights.size() || m.particles.empty())
      throw InputError(source + ": marker " + m.name + " has no particles or mismatched weights");
    for (auto p : m.particles)
      if (p >= n) throw InputError(source + ": marker " + m.name + " refers to particle " + std::to_string(p) + " of " + std::to_string(n));
  }
}

}  // namespace lungmps
