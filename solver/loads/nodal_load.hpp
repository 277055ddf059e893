#pragma once
// Dead nodal loads (surface_radial, bottom_pressure, surface_traction, body_force): full-scale
// forces on chosen particles, fixed in the reference directions and scaled by the load's time
// profile, f_i(t) = s(t) F_i. A body force keeps only its acceleration, F_i = m_i a: no per-particle
// forces for a load on every particle.
//
// NodalBasis gives them consistent nodal forces (solver.md 4.5): for a uniform stress sigma,
// F_i = -f_int_i(eps) of the uniform strain eps = C^-1 sigma of the same particles with one
// material, so that the uniform state is in exact discrete equilibrium with the load (the patch
// test) for either formulation. For sigma = I these are the nodal area vectors A_i of a unit
// pleural pressure.
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "solver/formulation.hpp"
#include "solver/parts.hpp"

namespace lungmps::solver {

class NodalLoad final : public Load {
 public:
  NodalLoad(std::string type, Profile profile) : type_(std::move(type)), profile_(std::move(profile)) {}
  std::string type() const override { return type_; }
  std::size_t particles() const override { return idx_.size(); }
  void add_forces(const Model& m, const State& s, double t, double scale, Forces& f) const override;
  double power(const Model& m, const State& s, double t, double scale) const override;
  double net_force_fraction() const override;

  // Build: a particle's full-scale force (N), or a body acceleration (m/s^2) for every particle added.
  void add(std::size_t i, double fx, double fy, double fz);
  void set_acceleration(const double a[3]);
  void add_mass(std::size_t i, double mass);
  // Throws "<where> applies to no particle" when nothing was added.
  void check_not_empty(const std::string& where) const;

 private:
  // Full-scale force on the q-th particle (i = idx_[q]).
  void force(const std::vector<double>& mass, std::size_t q, double f[3]) const {
    if (per_mass_) {
      const double m = mass[idx_[q]];
      for (int a = 0; a < 3; ++a) f[a] = m * accel_[a];
    } else {
      f[0] = fx_[q];
      f[1] = fy_[q];
      f[2] = fz_[q];
    }
  }
  std::string type_;
  Profile profile_;
  std::vector<std::uint32_t> idx_;
  std::vector<double> fx_, fy_, fz_;  // full-scale forces (N); empty for a body force
  bool per_mass_ = false;
  double accel_[3] = {0, 0, 0};
  double total_n_ = 0;  // sum of |F_i|
};

// The consistent nodal forces of uniform stresses on the model's particles. It computes on the
// simulation's own state and force buffers (no copy of the model: the setup's peak memory), which
// it leaves at rest; where the particles carry more than one material, the model's material table
// is swapped for one of the commonest material's on first use and put back when the basis goes.
class NodalBasis {
 public:
  NodalBasis(Model& m, const SceneConfig& sc, State& rest_state, Forces& scratch);
  ~NodalBasis();
  NodalBasis(const NodalBasis&) = delete;
  NodalBasis& operator=(const NodalBasis&) = delete;
  // F_i of the uniform stress sig (row-major 3 x 3, Pa).
  void uniform_stress(const double sig[9], std::vector<double>& ox, std::vector<double>& oy, std::vector<double>& oz);
  struct Area {
    std::vector<double> x, y, z;  // A_i (m^2)
    double max = 0;               // max |A_i|
    double norm(std::size_t i) const { return std::sqrt(x[i] * x[i] + y[i] * y[i] + z[i] * z[i]); }
  };
  // The nodal area vectors (sigma = I), computed once.
  const Area& area();

 private:
  void prepare();
  Model& m_;
  const SceneConfig& sc_;
  State& st_;
  Forces& fo_;
  std::unique_ptr<Formulation> uf_;
  Material ref_;
  std::vector<Material> materials_;
  std::vector<Model::Constants> constants_;
  bool swapped_ = false;
  std::unique_ptr<Area> area_;
};

// The selection of a load: 1 for the particles in its region.
std::vector<std::uint8_t> region_mask(const BuildContext& ctx, const Region& g);
// Calls f(i) for each particle of `take` that a surface load acts on: not on the open surface (cut
// tissue carries no surface load) and, with `need_area`, with a non-zero area vector (|A_i| > 1e-9
// max |A|): the near-surface layers within the support carry part of a consistent load, with
// either sign, not only the particles flagged as surface.
void for_each_loaded(BuildContext& ctx, const std::vector<std::uint8_t>& take, bool need_area, const std::function<void(std::size_t)>& f);

}  // namespace lungmps::solver
