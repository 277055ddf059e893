#include "particles/particle_set.hpp"

#include <cmath>
#include <type_traits>

#include "particles/error.hpp"

namespace lungmps {

void ParticleSet::resize(std::size_t n) {
  for_each_array([n](auto& v) { v.resize(n); });
}

ParticleSet ParticleSet::subset(const std::vector<std::size_t>& keep) const {
  ParticleSet out = *this;
  out.markers.clear();
  auto pick = [&keep](auto& v) {
    std::decay_t<decltype(v)> w;
    w.reserve(keep.size());
    for (std::size_t i : keep) w.push_back(v[i]);
    v.swap(w);
  };
  out.for_each_array(pick);
  if (!out.hu.empty()) pick(out.hu);
  return out;
}

void ParticleSet::push(double x_mm, double y_mm, double z_mm, std::uint8_t lab, double vol_mm3, bool surf) {
  x.push_back(x_mm);
  y.push_back(y_mm);
  z.push_back(z_mm);
  id.push_back(std::int64_t(id.size()));
  label.push_back(lab);
  volume_mm3.push_back(vol_mm3);
  surface.push_back(surf);
  nx.push_back(0);
  ny.push_back(0);
  nz.push_back(0);
  depth_mm.push_back(0);
}

ParticleSet lattice_block(int nx, int ny, int nz, double dl, std::uint8_t label) {
  ParticleSet ps;
  ps.spacing_mm = dl;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        ps.push((i + 0.5) * dl, (j + 0.5) * dl, (k + 0.5) * dl, label, dl * dl * dl,
                i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1);
  return ps;
}

ParticleSet lattice_sphere(double R_dl, double dl, std::uint8_t label) {
  ParticleSet ps;
  ps.spacing_mm = dl;
  const int n = int(std::ceil(R_dl)) + 1;
  auto inside = [&](int i, int j, int k) { return i * i + j * j + k * k <= R_dl * R_dl + 1e-9; };
  for (int k = -n; k <= n; ++k)
    for (int j = -n; j <= n; ++j)
      for (int i = -n; i <= n; ++i)
        if (inside(i, j, k))
          ps.push(i * dl, j * dl, k * dl, label, dl * dl * dl,
                  !inside(i + 1, j, k) || !inside(i - 1, j, k) || !inside(i, j + 1, k) || !inside(i, j - 1, k) || !inside(i, j, k + 1) ||
                      !inside(i, j, k - 1));
  return ps;
}

void ParticleSet::validate(const std::string& source) const {
  const std::size_t n = x.size();
  if (y.size() != n || z.size() != n || id.size() != n || label.size() != n || volume_mm3.size() != n || surface.size() != n ||
      nx.size() != n || ny.size() != n || nz.size() != n || depth_mm.size() != n)
    throw InputError(source + ": particle arrays differ in length");
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(z[i]))
      throw InputError(source + ": particle " + std::to_string(i) + " (id " + std::to_string(id[i]) + ") has a non-finite position");
    if (!std::isfinite(volume_mm3[i]) || volume_mm3[i] <= 0)
      throw InputError(source + ": particle " + std::to_string(i) + " has volume " + std::to_string(volume_mm3[i]) +
                       " mm^3; volumes must be positive");
    if (!std::isfinite(nx[i]) || !std::isfinite(ny[i]) || !std::isfinite(nz[i]) || !std::isfinite(depth_mm[i]))
      throw InputError(source + ": particle " + std::to_string(i) + " has a non-finite normal or depth");
  }
  if (!hu.empty() && hu.size() != n)
    throw InputError(source + ": point array 'hu' has " + std::to_string(hu.size()) + " values for " + std::to_string(n) + " particles");
  for (std::size_t i = 0; i < hu.size(); ++i)
    if (!std::isfinite(hu[i])) throw InputError(source + ": particle " + std::to_string(i) + " has a non-finite 'hu'");
  for (const auto& m : markers) {
    if (m.particles.size() != m.weights.size() || m.particles.empty())
      throw InputError(source + ": marker " + m.name + " has no particles or mismatched weights");
    for (auto p : m.particles)
      if (p >= n) throw InputError(source + ": marker " + m.name + " refers to particle " + std::to_string(p) + " of " + std::to_string(n));
  }
}

}  // namespace lungmps
