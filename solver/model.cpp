#include "solver/model.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/units.hpp"

namespace lungmps::solver {

Model build_model(const ParticleSet& ps, double support_dl, const std::vector<Material>& materials,
                  const std::vector<int>& material_of_label) {
  Model m;
  m.n = ps.size();
  if (m.n == 0) throw InputError("the particle set is empty");
  m.dl = units::mm_to_si(ps.spacing_mm);
  m.support = support_dl * m.dl;
  m.materials = materials;
  m.X.resize(m.n);
  m.Y.resize(m.n);
  m.Z.resize(m.n);
  m.volume.resize(m.n);
  m.mass.resize(m.n);
  m.inertia.resize(m.n);
  m.mat.resize(m.n);
  m.lam.resize(m.n);
  m.mu.resize(m.n);
  m.eta.resize(m.n);
  m.rho.resize(m.n);
  m.label = ps.label;
  m.surface = ps.surface;
  m.nx = ps.nx;
  m.ny = ps.ny;
  m.nz = ps.nz;
  m.fixed_mask.assign(m.n, 0);
  for (std::size_t i = 0; i < m.n; ++i) {
    m.X[i] = units::mm_to_si(ps.x[i]);
    m.Y[i] = units::mm_to_si(ps.y[i]);
    m.Z[i] = units::mm_to_si(ps.z[i]);
    const int mi = material_of_label[ps.label[i]];
    if (mi < 0) throw UsageError("no material for label " + std::to_string(ps.label[i]));
    m.mat[i] = std::uint16_t(mi);
    const auto& mt = materials[std::size_t(mi)];
    m.volume[i] = units::mm3_to_si(ps.volume_mm3[i]);
    m.mass[i] = mt.density_kg_m3 * m.volume[i];
    m.inertia[i] = m.mass[i] * m.dl * m.dl / 6;
    m.lam[i] = mt.lambda();
    m.mu[i] = mt.mu();
    m.eta[i] = mt.eta();
    m.rho[i] = mt.density_kg_m3;
  }
  m.nb = build_neighbours(m.X.data(), m.Y.data(), m.Z.data(), m.n, m.support);
  // n0 and lambda0 from the fullest (interior) particle of the actual set (spec 2).
  double best_n = 0, best_s2 = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    double ni = 0, s2 = 0;
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
      const std::size_t j = m.nb.index[q];
      const double dx = m.X[j] - m.X[i], dy = m.Y[j] - m.Y[i], dz = m.Z[j] - m.Z[i];
      const double r = std::sqrt(dx * dx + dy * dy + dz * dz), w = mps_weight(r, m.support);
      ni += w;
      s2 += r * r * w;
    }
    if (ni > best_n * (1 + 1e-12)) { best_n = ni; best_s2 = s2; }
  }
  m.n0 = best_n;
  m.lambda0 = best_n > 0 ? best_s2 / best_n : 0;
  if (!(m.n0 > 0)) throw InputError("the particles have no neighbours within " + std::to_string(support_dl) + " spacings");
  return m;
}

}  // namespace lungmps::solver
