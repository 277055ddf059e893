#include "particles/lattice_sites.hpp"

#include <cmath>

namespace lungmps {

LatticeSites::LatticeSites(const ParticleSet& ps) : ps_(ps), site_(ps.size()) {
  index_.reserve(ps.size());
  const auto& A = ps.lattice_axes;  // row-major, columns the axes
  for (std::size_t i = 0; i < ps.size(); ++i) {
    const double d[3] = {ps.x[i] - ps.x[0], ps.y[i] - ps.y[0], ps.z[i] - ps.z[0]};
    for (int a = 0; a < 3; ++a) {
      double c = 0;
      for (int r = 0; r < 3; ++r) c += A[std::size_t(3 * r + a)] * d[r];
      site_[i][std::size_t(a)] = std::lround(c / ps.spacing_mm);
    }
    index_.emplace(key(site_[i]), i);
  }
}

std::array<double, 3> LatticeSites::axis(int a) const {
  const auto& A = ps_.lattice_axes;
  return {A[std::size_t(a)], A[std::size_t(3 + a)], A[std::size_t(6 + a)]};
}

}  // namespace lungmps
