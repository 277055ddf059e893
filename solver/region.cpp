#include "solver/region.hpp"

#include <algorithm>

namespace lungmps::solver {

RegionSelector::RegionSelector(const ParticleSet& ps) : ps_(ps), sup_(ps.superior_z) {
  hmin_.fill(1e300);
  hmax_.fill(-1e300);
  for (std::size_t i = 0; i < ps.size(); ++i) {
    hmin_[ps.label[i]] = std::min(hmin_[ps.label[i]], sup_ * ps.z[i]);
    hmax_[ps.label[i]] = std::max(hmax_[ps.label[i]], sup_ * ps.z[i]);
  }
}

bool RegionSelector::contains(const Region& g, std::size_t i) const {
  const auto& ps = ps_;
  if (!g.labels.empty() && std::find(g.labels.begin(), g.labels.end(), long(ps.label[i])) == g.labels.end()) return false;
  const double h = sup_ * ps.z[i];
  if (g.top_mm > 0 && h < hmax_[ps.label[i]] - g.top_mm) return false;
  if (g.bottom_mm > 0 && h > hmin_[ps.label[i]] + g.bottom_mm) return false;
  const double extent = hmax_[ps.label[i]] - hmin_[ps.label[i]];
  if (g.top_fraction > 0 && h < hmax_[ps.label[i]] - g.top_fraction * extent) return false;
  if (g.bottom_fraction > 0 && h > hmin_[ps.label[i]] + g.bottom_fraction * extent) return false;
  if (g.has_box) {
    const double p[3] = {ps.x[i], ps.y[i], ps.z[i]};
    for (int a = 0; a < 3; ++a)
      if (p[a] < g.box_min_mm[std::size_t(a)] || p[a] > g.box_max_mm[std::size_t(a)]) return false;
  }
  return true;
}

}  // namespace lungmps::solver
