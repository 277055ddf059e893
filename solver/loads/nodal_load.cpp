#include "solver/loads/nodal_load.hpp"

#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "solver/region.hpp"
#include "solver/registry.hpp"

namespace lungmps::solver {

void NodalLoad::add(std::size_t i, double fx, double fy, double fz) {
  idx_.push_back(std::uint32_t(i));
  fx_.push_back(fx);
  fy_.push_back(fy);
  fz_.push_back(fz);
  total_n_ += std::sqrt(fx * fx + fy * fy + fz * fz);
}

void NodalLoad::set_acceleration(const double a[3]) {
  per_mass_ = true;
  for (int k = 0; k < 3; ++k) accel_[k] = a[k];
}

void NodalLoad::add_mass(std::size_t i, double mass) {
  idx_.push_back(std::uint32_t(i));
  total_n_ += mass * std::sqrt(accel_[0] * accel_[0] + accel_[1] * accel_[1] + accel_[2] * accel_[2]);
}

void NodalLoad::check_not_empty(const std::string& where) const {
  if (idx_.empty()) throw UsageError(where + " applies to no particle");
}

void NodalLoad::add_forces(const Model& m, const State&, double t, double scale, Forces& f) const {
  const double k = scale * profile_.factor(t);
  if (k == 0) return;
  for (std::size_t q = 0; q < idx_.size(); ++q) {
    const auto i = idx_[q];
    double fq[3];
    force(m.mass, q, fq);
    f.fx[i] += k * fq[0];
    f.fy[i] += k * fq[1];
    f.fz[i] += k * fq[2];
  }
}

double NodalLoad::power(const Model& m, const State& s, double t, double scale) const {
  const double k = scale * profile_.factor(t);
  double p = 0;
  for (std::size_t q = 0; q < idx_.size(); ++q) {
    const auto i = idx_[q];
    double fq[3];
    force(m.mass, q, fq);
    p += k * (fq[0] * s.vx[i] + fq[1] * s.vy[i] + fq[2] * s.vz[i]);
  }
  return p;
}

double NodalLoad::net_force_fraction() const {
  if (per_mass_ || !(total_n_ > 0)) return -1;
  double f[3] = {0, 0, 0};
  for (std::size_t q = 0; q < fx_.size(); ++q) {
    f[0] += fx_[q];
    f[1] += fy_[q];
    f[2] += fz_[q];
  }
  return std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) / total_n_;
}

NodalBasis::NodalBasis(Model& m, const SceneConfig& sc, State& rest_state, Forces& scratch)
    : m_(m), sc_(sc), st_(rest_state), fo_(scratch) {}

NodalBasis::~NodalBasis() {
  if (!swapped_) return;
  m_.materials.swap(materials_);
  m_.constants.swap(constants_);
}

void NodalBasis::prepare() {
  if (uf_) return;
  std::vector<std::size_t> per(m_.materials.size(), 0);
  for (auto mi : m_.mat) ++per[mi];
  ref_ = m_.materials[std::size_t(std::max_element(per.begin(), per.end()) - per.begin())];
  bool mixed = false;
  for (std::size_t k = 0; k < per.size(); ++k)
    mixed |= per[k] > 0 && (m_.materials[k].lambda() != ref_.lambda() || m_.materials[k].mu() != ref_.mu());
  if (mixed) {
    materials_.assign(m_.materials.size(), ref_);
    constants_ = material_constants(materials_);
    m_.materials.swap(materials_);
    m_.constants.swap(constants_);
    swapped_ = true;
  }
  uf_ = make_formulation(sc_);
  uf_->setup(m_);
}

void NodalBasis::uniform_stress(const double sig[9], std::vector<double>& ox, std::vector<double>& oy, std::vector<double>& oz) {
  prepare();
  const std::size_t n = m_.n;
  // eps = ((1 + nu) sigma - nu tr(sigma) I) / E, applied with a small scale delta.
  const double delta = 1e-6, E = ref_.youngs_modulus_pa, nu = ref_.poisson_ratio;
  const double tr = sig[0] + sig[4] + sig[8];
  double e[9];
  for (int k = 0; k < 9; ++k) e[k] = delta * ((1 + nu) * sig[k] - (k % 4 == 0 ? nu * tr : 0.0)) / E;
  for_each_particle(n, [&](std::size_t i) {  // at rest: identity orientations
    const double X = m_.X[i], Y = m_.Y[i], Z = m_.Z[i];
    st_.x[i] = X + e[0] * X + e[1] * Y + e[2] * Z;
    st_.y[i] = Y + e[3] * X + e[4] * Y + e[5] * Z;
    st_.z[i] = Z + e[6] * X + e[7] * Y + e[8] * Z;
  });
  uf_->forces(st_, fo_);
  ox.resize(n);
  oy.resize(n);
  oz.resize(n);
  for_each_particle(n, [&](std::size_t i) {
    ox[i] = -fo_.fx[i] / delta;
    oy[i] = -fo_.fy[i] / delta;
    oz[i] = -fo_.fz[i] / delta;
  });
  st_.x = m_.X;
  st_.y = m_.Y;
  st_.z = m_.Z;
  fo_.zero();
}

const NodalBasis::Area& NodalBasis::area() {
  if (!area_) {
    area_ = std::make_unique<Area>();
    const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    uniform_stress(I, area_->x, area_->y, area_->z);
    for (std::size_t i = 0; i < m_.n; ++i) area_->max = std::max(area_->max, area_->norm(i));
  }
  return *area_;
}

std::vector<std::uint8_t> region_mask(const BuildContext& ctx, const Region& g) {
  std::vector<std::uint8_t> take(ctx.model.n, 0);
  for (std::size_t i = 0; i < ctx.model.n; ++i) take[i] = ctx.region.contains(g, i);
  return take;
}

void for_each_loaded(BuildContext& ctx, const std::vector<std::uint8_t>& take, bool need_area, const std::function<void(std::size_t)>& f) {
  const NodalBasis::Area* a = need_area ? &ctx.basis.area() : nullptr;
  for (std::size_t i = 0; i < ctx.model.n; ++i) {
    if (!take[i] || ctx.ps.surface[i] == kOpenSurface) continue;
    if (a && !(a->norm(i) > 1e-9 * a->max)) continue;
    f(i);
  }
}

}  // namespace lungmps::solver
