#include "solver/model.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/units.hpp"

namespace lungmps::solver {

std::vector<Model::Constants> material_constants(const std::vector<Material>& materials) {
  std::vector<Model::Constants> c;
  for (const auto& mt : materials) c.push_back({mt.lambda(), mt.mu(), mt.eta()});
  return c;
}

Model build_model(const ParticleSet& ps, double support_dl, const std::vector<Material>& materials,
                  const std::vector<int>& material_of_label, const std::vector<int>* material_of_particle) {
  Model m;
  m.n = ps.size();
  if (m.n == 0) throw InputError("the particle set is empty");
  m.dl = units::mm_to_si(ps.spacing_mm);
  m.support = support_dl * m.dl;
  m.materials = materials;
  m.constants = material_constants(materials);
  m.X.resize(m.n);
  m.Y.resize(m.n);
  m.Z.resize(m.n);
  m.volume.resize(m.n);
  m.mass.resize(m.n);
  m.mat.resize(m.n);
  m.fixed_mask.assign(m.n, 0);
  for (std::size_t i = 0; i < m.n; ++i) {
    m.X[i] = units::mm_to_si(ps.x[i]);
    m.Y[i] = units::mm_to_si(ps.y[i]);
    m.Z[i] = units::mm_to_si(ps.z[i]);
    const int mi = material_of_particle ? (*material_of_particle)[i] : material_of_label[ps.label[i]];
    if (mi < 0) throw UsageError("no material for label " + std::to_string(ps.label[i]));
    m.mat[i] = std::uint16_t(mi);
    const auto& mt = materials[std::size_t(mi)];
    m.volume[i] = units::mm3_to_si(ps.volume_mm3[i]);
    m.mass[i] = mt.density_kg_m3 * m.volume[i];
  }
  m.pairs = build_neighbours(m.X.data(), m.Y.data(), m.Z.data(), m.n, m.support, Rows::upper);
  // The two lungs are separate bodies (each in its own pleural sac): no pair joins a right-lung
  // particle (label 1) to a left-lung one (label 2), however close they lie at a junction.
  m.pairs_between_lungs_dropped = drop_pairs(m.pairs, [&](std::size_t i, std::size_t j) {
    return (ps.label[i] == 1 && ps.label[j] == 2) || (ps.label[i] == 2 && ps.label[j] == 1);
  });
  // n0 and lambda0 from the fullest (interior) particle of the actual set (solver.md 2): the weight sums
  // of each particle, accumulated over its pairs at both ends.
  double best_n = 0, best_s2 = 0;
  auto id_of = [&](std::size_t i) { return ps.id.size() == m.n ? ps.id[i] : std::int64_t(i); };
  {
    std::vector<double> ni(m.n, 0.0), s2(m.n, 0.0);
    for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
      const double dx = m.X[j] - m.X[i], dy = m.Y[j] - m.Y[i], dz = m.Z[j] - m.Z[i];
      const double r2 = dx * dx + dy * dy + dz * dz, w = mps_weight(std::sqrt(r2), m.support);
      // Two particles at one place have no reference direction (1/|r0| in every pair kernel).
      if (r2 < 1e-6 * m.dl * m.dl)
        throw InputError("particles " + std::to_string(id_of(i)) + " and " + std::to_string(id_of(j)) + " lie " +
                         std::to_string(units::si_to_mm(std::sqrt(r2))) + " mm apart (spacing " + std::to_string(ps.spacing_mm) +
                         " mm): duplicated or overlapping particles");
      ni[i] += w;
      ni[j] += w;
      s2[i] += r2 * w;
      s2[j] += r2 * w;
    });
    for (std::size_t i = 0; i < m.n; ++i)
      if (ni[i] > best_n * (1 + 1e-12)) {
        best_n = ni[i];
        best_s2 = s2[i];
      }
    m.number_density = std::move(ni);
  }
  m.n0 = best_n;
  m.lambda0 = best_n > 0 ? best_s2 / best_n : 0;
  if (!(m.n0 > 0)) throw InputError("the particles have no neighbours within " + std::to_string(support_dl) + " spacings");
  return m;
}

namespace {
template <typename F>
double max_over_present(const Model& m, F speed) {
  std::vector<char> used(m.materials.size(), 0);
  for (auto k : m.mat) used[k] = 1;
  double c = 0;
  for (std::size_t k = 0; k < m.materials.size(); ++k)
    if (used[k]) c = std::max(c, speed(m.materials[k]));
  return c;
}
}  // namespace

double Model::max_c_p() const {
  return max_over_present(*this, [](const Material& mt) { return mt.c_p(); });
}
double Model::max_c_s() const {
  return max_over_present(*this, [](const Material& mt) { return mt.c_s(); });
}

}  // namespace lungmps::solver
