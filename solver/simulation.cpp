#include "solver/simulation.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <sstream>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "particles/voxelize.hpp"
#include "solver/registry.hpp"

namespace lungmps::solver {

namespace {

// Superior/inferior extent (mm) of each label, for regions relative to the top or bottom: in the
// superior coordinate h = superior_z * z, so that "top" is the anatomy's apex side.
struct LabelExtent {
  std::array<double, 256> zmin, zmax;  // of h
  double sup = 1;
  explicit LabelExtent(const ParticleSet& ps) : sup(ps.superior_z) {
    zmin.fill(1e300);
    zmax.fill(-1e300);
    for (std::size_t i = 0; i < ps.size(); ++i) {
      zmin[ps.label[i]] = std::min(zmin[ps.label[i]], sup * ps.z[i]);
      zmax[ps.label[i]] = std::max(zmax[ps.label[i]], sup * ps.z[i]);
    }
  }
};

bool in_region(const Region& g, const ParticleSet& ps, const LabelExtent& ext, std::size_t i) {
  if (!g.labels.empty() && std::find(g.labels.begin(), g.labels.end(), long(ps.label[i])) == g.labels.end()) return false;
  const double h = ext.sup * ps.z[i];
  if (g.top_mm > 0 && h < ext.zmax[ps.label[i]] - g.top_mm) return false;
  if (g.bottom_mm > 0 && h > ext.zmin[ps.label[i]] + g.bottom_mm) return false;
  if (g.has_box) {
    const double p[3] = {ps.x[i], ps.y[i], ps.z[i]};
    for (int a = 0; a < 3; ++a)
      if (p[a] < g.box_min_mm[std::size_t(a)] || p[a] > g.box_max_mm[std::size_t(a)]) return false;
  }
  return true;
}

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(3);
  s << x;
  return s.str();
}

// q <- exp(1/2 w dt) (x) q, exact for constant w over the step; keeps |q| = 1.
inline void rotate_quaternion(double& qw, double& qx, double& qy, double& qz, double wx, double wy, double wz, double dt) {
  const double wn = std::sqrt(wx * wx + wy * wy + wz * wz);
  if (wn * dt < 1e-300) return;
  const double h = 0.5 * wn * dt, c = std::cos(h), sn = std::sin(h) / wn;
  const double aw = c, ax = wx * sn, ay = wy * sn, az = wz * sn;
  const double nw = aw * qw - ax * qx - ay * qy - az * qz;
  const double nx = aw * qx + ax * qw + ay * qz - az * qy;
  const double ny = aw * qy - ax * qz + ay * qw + az * qx;
  const double nz = aw * qz + ax * qy - ay * qx + az * qw;
  const double inv = 1.0 / std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
  qw = nw * inv;
  qx = nx * inv;
  qy = ny * inv;
  qz = nz * inv;
}

}  // namespace

Simulation::Simulation(const ParticleSet& ps, const SceneConfig& scene, const TargetSurfaces* targets,
                       const VectorVolume* displacement_mm)
    : scene_(scene), tuner_(omp_get_max_threads()) {
  // Materials by label: every label the particles carry needs one.
  std::vector<int> mat_of_label(256, -1);
  for (std::size_t m = 0; m < scene_.materials.size(); ++m)
    for (long l : scene_.material_labels[m]) mat_of_label[std::size_t(l)] = int(m);
  std::vector<std::size_t> count(256, 0);
  for (auto l : ps.label) ++count[l];
  for (int l = 0; l < 256; ++l)
    if (count[std::size_t(l)] && mat_of_label[std::size_t(l)] < 0) {
      std::string known;
      for (const auto& m : scene_.materials) known += (known.empty() ? "" : ", ") + m.name;
      throw UsageError("the particles carry label " + std::to_string(l) + " (" + std::to_string(count[std::size_t(l)]) +
                       " particles) but no scene material lists it (materials: " + known + ")");
    }
  // Tissue from the CT: a material with ct_stiffness_exponent p > 0 becomes bands of 5 % in the
  // tissue fraction ratio r = f_i / f_ref (E r^p, rho 1000 f kg/m^3; see Material), each particle in
  // its band.
  std::vector<Material> mats = scene_.materials;
  std::vector<int> mat_of_particle;
  if (std::any_of(mats.begin(), mats.end(), [](const Material& m) { return m.ct_stiffness_exponent > 0; })) {
    for (const auto& m : mats)
      if (m.ct_stiffness_exponent > 0 && ps.hu.empty())
        throw UsageError("materials." + m.name + ".ct_stiffness_exponent needs each particle's HU: voxelize with --ct (the start CT)");
    auto fraction = [&](std::size_t i) { return std::clamp((double(ps.hu[i]) + 1000.0) / 1000.0, 0.02, 1.2); };
    std::vector<double> f_ref(mats.size(), 1.0);
    for (std::size_t m = 0; m < scene_.materials.size(); ++m) {
      if (!(mats[m].ct_stiffness_exponent > 0)) continue;
      std::vector<double> f;
      for (std::size_t i = 0; i < ps.size(); ++i)
        if (mat_of_label[ps.label[i]] == int(m)) f.push_back(fraction(i));
      if (f.empty()) continue;
      std::nth_element(f.begin(), f.begin() + long(f.size() / 2), f.end());
      f_ref[m] = f[f.size() / 2];
    }
    std::map<std::pair<int, long>, int> band;
    mat_of_particle.resize(ps.size());
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const int m = mat_of_label[ps.label[i]];
      const Material& base = scene_.materials[std::size_t(m)];
      if (!(base.ct_stiffness_exponent > 0)) {
        mat_of_particle[i] = m;
        continue;
      }
      const long k = std::lround(std::log(fraction(i) / f_ref[std::size_t(m)]) / std::log(1.05));
      auto it = band.find({m, k});
      if (it == band.end()) {
        Material b = base;
        const double r = std::pow(1.05, double(k));
        b.name = base.name + "@" + std::to_string(k);
        b.youngs_modulus_pa = base.youngs_modulus_pa * std::pow(r, base.ct_stiffness_exponent);
        b.density_kg_m3 = 1000.0 * f_ref[std::size_t(m)] * r;  // the band's f, on the CT's own density scale
        if (mats.size() >= 65535) throw UsageError("too many materials from the CT");
        mats.push_back(b);
        it = band.emplace(std::make_pair(m, k), int(mats.size()) - 1).first;
      }
      mat_of_particle[i] = it->second;
    }
  }
  form_ = make_formulation(scene_);
  model_ = build_model(ps, form_->support_dl(), mats, mat_of_label, mat_of_particle.empty() ? nullptr : &mat_of_particle);
  form_->setup(model_);
  build_constraints(ps, displacement_mm);
  {
    bool any = false;
    for (std::size_t i = 0; i < model_.n; ++i) any |= model_.eta_of(i) > 0;
    if (any) visc_ = std::make_unique<Viscosity>(model_);
  }
  // State: at rest in the reference configuration.
  const std::size_t n = model_.n;
  state_.x = model_.X;
  state_.y = model_.Y;
  state_.z = model_.Z;
  state_.vx.assign(n, 0);
  state_.vy.assign(n, 0);
  state_.vz.assign(n, 0);
  if (form_->has_rotation()) {
    state_.qw.assign(n, 1);
    state_.qx.assign(n, 0);
    state_.qy.assign(n, 0);
    state_.qz.assign(n, 0);
    state_.wx.assign(n, 0);
    state_.wy.assign(n, 0);
    state_.wz.assign(n, 0);
  }
  f_.resize(n, form_->has_rotation());  // f2_ only for the integrators that use it (rk4, relax)
  build_loads(ps, targets, displacement_mm);
  choose_dt();
}

std::size_t Simulation::prescribed_particles() const {
  std::size_t k = 0;
  for (const auto& p : prescribed_) k += p.idx.size();
  return k;
}

void Simulation::build_constraints(const ParticleSet& ps, const VectorVolume* displacement_mm) {
  const std::size_t n = model_.n;
  const LabelExtent ext(ps);
  for (std::size_t c = 0; c < scene_.constraints.size(); ++c) {
    const auto& cs = scene_.constraints[c];
    std::size_t hit = 0;
    if (cs.type == "prescribed_displacement") {
      if (!displacement_mm || displacement_mm->data.empty())
        throw UsageError("constraints[" + std::to_string(c) +
                         "] (prescribed_displacement) needs a displacement field: give --target-displacement");
      Prescribed pr;
      pr.profile = cs.profile;
      const auto& g = displacement_mm->grid;
      std::size_t outside = 0;
      for (std::size_t i = 0; i < n; ++i) {
        if ((cs.surface_only && !ps.surface[i]) || (ps.surface[i] == 2 && !cs.include_open) || !in_region(cs.region, ps, ext, i))
          continue;
        const Vec3d X{units::si_to_mm(model_.X[i]), units::si_to_mm(model_.Y[i]), units::si_to_mm(model_.Z[i])};
        std::size_t lin;
        if (!g.nearest_voxel(X, &lin)) ++outside;
        const auto u = sample_vector(*displacement_mm, X);
        pr.idx.push_back(std::uint32_t(i));
        pr.ux.push_back(units::mm_to_si(u[0]));
        pr.uy.push_back(units::mm_to_si(u[1]));
        pr.uz.push_back(units::mm_to_si(u[2]));
        model_.fixed_mask[i] = 7;
      }
      if (outside * 20 > pr.idx.size())
        throw UsageError("constraints[" + std::to_string(c) + "] (prescribed_displacement): " + std::to_string(outside) + " of " +
                         std::to_string(pr.idx.size()) + " particles lie outside the displacement field's grid (another frame?)");
      hit = pr.idx.size();
      if (hit) prescribed_.push_back(std::move(pr));
    } else if (cs.type == "fixed") {
      std::uint8_t mask = 0;
      for (char ch : cs.components) mask |= std::uint8_t(1u << (ch - 'x'));
      for (std::size_t i = 0; i < n; ++i)
        if (in_region(cs.region, ps, ext, i)) { model_.fixed_mask[i] |= mask; ++hit; }
    } else {  // rib_cage
      RibCage rc;
      rc.cap_x = units::mm_to_si(cs.lr_mm);
      rc.cap_y = units::mm_to_si(cs.ap_mm);
      for (std::size_t i = 0; i < n; ++i)
        if ((!cs.surface_only || ps.surface[i]) && in_region(cs.region, ps, ext, i)) rc.idx.push_back(std::uint32_t(i));
      hit = rc.idx.size();
      cages_.push_back(std::move(rc));
    }
    if (!hit) throw UsageError("constraints[" + std::to_string(c) + "] (" + cs.type + ") applies to no particle");
  }
  for (std::size_t i = 0; i < n; ++i)
    if (model_.fixed_mask[i] != 7) free_.push_back(std::uint32_t(i));
}

void Simulation::build_loads(const ParticleSet& ps, const TargetSurfaces* targets, const VectorVolume* displacement_mm) {
  if (scene_.loads.empty()) return;
  const std::size_t n = model_.n;
  const LabelExtent ext(ps);
  // Consistent nodal forces (spec 4.5): for a uniform stress sigma, f_i = -f_int_i of the uniform
  // strain C^-1 sigma of the same particles with one material, so that the uniform state is in
  // exact discrete equilibrium with the load (the patch test), for either formulation. For
  // sigma = I this is the nodal area vector A_i of a unit pleural pressure.
  //
  // No copy of the model (the setup's peak memory): where the particles carry more than one
  // material, model_'s material table is swapped for one of the commonest material's while the
  // loads are built and put back when this returns (or throws); the strained states are set in the
  // simulation's own state and force buffer, which are put back at rest.
  struct OneMaterial {
    Model& m;
    std::vector<Material> materials;
    std::vector<Model::Constants> constants;
    bool swapped = false;
    ~OneMaterial() {
      if (!swapped) return;
      m.materials.swap(materials);
      m.constants.swap(constants);
    }
  } one{model_, {}, {}};
  Material ref;
  {
    std::vector<std::size_t> per(model_.materials.size(), 0);
    for (auto mi : model_.mat) ++per[mi];
    ref = model_.materials[std::size_t(std::max_element(per.begin(), per.end()) - per.begin())];
    bool mixed = false;
    for (std::size_t k = 0; k < per.size(); ++k)
      mixed |= per[k] > 0 && (model_.materials[k].lambda() != ref.lambda() || model_.materials[k].mu() != ref.mu());
    if (mixed) {
      one.materials.assign(model_.materials.size(), ref);
      one.constants = material_constants(one.materials);
      model_.materials.swap(one.materials);
      model_.constants.swap(one.constants);
      one.swapped = true;
    }
  }
  auto uf = make_formulation(scene_);
  uf->setup(model_);
  auto nodal_forces = [&](const double sig[9], std::vector<double>& ox, std::vector<double>& oy, std::vector<double>& oz) {
    // eps = ((1 + nu) sigma - nu tr(sigma) I) / E, applied with a small scale delta.
    const double delta = 1e-6, E = ref.youngs_modulus_pa, nu = ref.poisson_ratio;
    const double tr = sig[0] + sig[4] + sig[8];
    double e[9];
    for (int k = 0; k < 9; ++k) e[k] = delta * ((1 + nu) * sig[k] - (k % 4 == 0 ? nu * tr : 0.0)) / E;
    State& st = state_;  // at rest: identity orientations
    for (std::size_t i = 0; i < n; ++i) {
      const double X = model_.X[i], Y = model_.Y[i], Z = model_.Z[i];
      st.x[i] = X + e[0] * X + e[1] * Y + e[2] * Z;
      st.y[i] = Y + e[3] * X + e[4] * Y + e[5] * Z;
      st.z[i] = Z + e[6] * X + e[7] * Y + e[8] * Z;
    }
    Forces& fo = f_;
    uf->forces(st, fo);
    ox.resize(n);
    oy.resize(n);
    oz.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      ox[i] = -fo.fx[i] / delta;
      oy[i] = -fo.fy[i] / delta;
      oz[i] = -fo.fz[i] / delta;
    }
    st.x = model_.X;
    st.y = model_.Y;
    st.z = model_.Z;
    fo.zero();
  };
  std::vector<double> ax, ay, az;
  {
    const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    nodal_forces(I, ax, ay, az);
  }
  // Label centroids for radial directions.
  std::map<int, std::array<double, 4>> cen;
  for (std::size_t i = 0; i < n; ++i) {
    auto& c = cen[ps.label[i]];
    c[0] += model_.X[i];
    c[1] += model_.Y[i];
    c[2] += model_.Z[i];
    c[3] += 1;
  }
  for (std::size_t li = 0; li < scene_.loads.size(); ++li) {
    const auto& ld = scene_.loads[li];
    NodalLoad nl;
    nl.type = ld.type;
    nl.profile = ld.profile;
    // A body force keeps its acceleration (f_i = m_i a), not a force per particle.
    nl.per_mass = ld.type == "body_force";
    if (nl.per_mass)
      for (int a = 0; a < 3; ++a) nl.accel[a] = ld.vector[std::size_t(a)];
    const double accel_norm = std::sqrt(nl.accel[0] * nl.accel[0] + nl.accel[1] * nl.accel[1] + nl.accel[2] * nl.accel[2]);
    auto add = [&](std::size_t i, double fx, double fy, double fz) {
      nl.idx.push_back(std::uint32_t(i));
      nl.fx.push_back(fx);
      nl.fy.push_back(fy);
      nl.fz.push_back(fz);
      nl.total_n += std::sqrt(fx * fx + fy * fy + fz * fz);
    };
    const double cosmax = std::cos(ld.max_angle_deg * 3.14159265358979323846 / 180);
    // Surface loads act on every particle with a non-zero area vector (the near-surface layers
    // within the support carry part of a consistent load, with either sign), not only on the
    // particles flagged as surface.
    double amax = 0;
    for (std::size_t i = 0; i < n; ++i) amax = std::max(amax, std::sqrt(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]));
    std::vector<std::uint8_t> take(n, 0);
    std::vector<double> tx, ty, tz;
    if (ld.type == "surface_traction" && ld.distribution != "area") {
      // Uniaxial stress along the traction direction: its consistent nodal forces.
      double sig[9];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) sig[3 * r + c] = ld.vector[std::size_t(r)] * ld.vector[std::size_t(c)];
      nodal_forces(sig, tx, ty, tz);
    }
    if (ld.type == "bottom_pressure") {
      // The lower surface: surface particles whose area vector points down (towards the anatomy's
      // inferior, -superior_z z) within the angle, and
      // the near-surface particles around them (within the support).
      std::vector<std::uint8_t> seed(n, 0);
      for (std::size_t i = 0; i < n; ++i) {
        const double A = std::sqrt(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]);
        if (ps.surface[i] && A > 1e-6 * amax && -ps.superior_z * az[i] / A >= cosmax && in_region(ld.region, ps, ext, i)) seed[i] = 1;
      }
      take = seed;
      for_each_pair(model_.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
        if (seed[i] && in_region(ld.region, ps, ext, j)) take[j] = 1;
        if (seed[j] && in_region(ld.region, ps, ext, i)) take[i] = 1;
      });
    } else {
      for (std::size_t i = 0; i < n; ++i) take[i] = in_region(ld.region, ps, ext, i);
    }
    if (ld.type == "target_surface") {
      if (!targets || targets->labels.empty())
        throw UsageError("loads[" + std::to_string(li) + "] (target_surface) needs a target: give the end-state labels (--target-labels)");
      const auto& T = *targets;
      const bool morph = T.start_sdf_mm.size() == T.labels.size();
      if (!T.via_sdf_mm.empty() && !morph)
        throw UsageError("loads[" + std::to_string(li) + "] (target_surface): targets on the way (phases) need the start surfaces (--start-labels)");
      for (const auto& v : T.via_sdf_mm)
        if (v.size() != T.labels.size()) throw UsageError("TargetSurfaces: a via target has " + std::to_string(v.size()) + " fields for " + std::to_string(T.labels.size()) + " labels");
      if (packed_.empty()) {
        // The box the pulled particles can reach: their start positions and the end surfaces of
        // their labels, grown by 20 mm; the fields are packed on it only (end fields first, then
        // the start fields, in label order).
        const auto& g0 = T.sdf_mm.front().grid;
        double lo_mm[3] = {1e300, 1e300, 1e300}, hi_mm[3] = {-1e300, -1e300, -1e300};
        auto grow_box = [&](const Vec3d& p) {
          for (int a = 0; a < 3; ++a) {
            lo_mm[a] = std::min(lo_mm[a], p[std::size_t(a)]);
            hi_mm[a] = std::max(hi_mm[a], p[std::size_t(a)]);
          }
        };
        for (std::size_t i = 0; i < n; ++i)
          if (ps.surface[i] && T.index_of(ps.label[i]) < T.labels.size()) grow_box(ps.position(i));
        auto grow_inside = [&](const Volume<float>& f) {  // the voxels inside a target surface
          for (std::size_t k = 0; k < f.grid.size[2]; ++k)
            for (std::size_t j = 0; j < f.grid.size[1]; ++j)
              for (std::size_t i = 0; i < f.grid.size[0]; ++i)
                if (f.at(i, j, k) <= 0) grow_box(f.grid.to_physical(double(i), double(j), double(k)));
        };
        for (const auto& f : T.sdf_mm) grow_inside(f);
        for (const auto& v : T.via_sdf_mm)
          for (const auto& f : v) grow_inside(f);
        std::array<long, 3> blo{0, 0, 0}, bhi{long(g0.size[0]), long(g0.size[1]), long(g0.size[2])};
        if (lo_mm[0] <= hi_mm[0]) {
          double ilo[3] = {1e300, 1e300, 1e300}, ihi[3] = {-1e300, -1e300, -1e300};
          for (int c = 0; c < 8; ++c) {
            const Vec3d p{(c & 1 ? hi_mm[0] + 20 : lo_mm[0] - 20), (c & 2 ? hi_mm[1] + 20 : lo_mm[1] - 20),
                          (c & 4 ? hi_mm[2] + 20 : lo_mm[2] - 20)};
            const auto idx = g0.to_index(p);
            for (int a = 0; a < 3; ++a) {
              ilo[a] = std::min(ilo[a], idx[a]);
              ihi[a] = std::max(ihi[a], idx[a]);
            }
          }
          for (int a = 0; a < 3; ++a) {
            blo[std::size_t(a)] = std::clamp(long(std::floor(ilo[a])), 0L, long(g0.size[std::size_t(a)]) - 1);
            bhi[std::size_t(a)] = std::clamp(long(std::ceil(ihi[a])) + 1, blo[std::size_t(a)] + 1, long(g0.size[std::size_t(a)]));
          }
        }
        for (const auto& f : T.sdf_mm) packed_.emplace_back(f, blo, bhi);
        if (morph)
          for (const auto& f : T.start_sdf_mm) packed_.emplace_back(f, blo, bhi);
        for (const auto& v : T.via_sdf_mm)  // then the via targets, each in label order
          for (const auto& f : v) packed_.emplace_back(f, blo, bhi);
      }
      TargetLoad tl;
      tl.n_via = T.via_sdf_mm.size();
      tl.profile = ld.profile;
      tl.k_pa_per_m = ld.stiffness_pa_per_mm * 1e3;
      tl.max_pull_m = units::mm_to_si(ld.max_pull_mm);
      tl.morph = morph;
      if (ld.morph == "displacement") {
        if (!displacement_mm || displacement_mm->data.empty())
          throw UsageError("loads[" + std::to_string(li) + "] (target_surface) morph \"displacement\" needs a displacement field: give --target-displacement");
        if (!morph)
          throw UsageError("loads[" + std::to_string(li) + "] (target_surface) morph \"displacement\" needs the start surfaces (TargetSurfaces::start_sdf_mm)");
        if (!T.via_sdf_mm.empty())
          throw UsageError("loads[" + std::to_string(li) + "] (target_surface) morph \"displacement\" carries one start -> end leg: give one target, not phases");
        if (path_.data.empty()) path_ = *displacement_mm;
        tl.path = &path_;
      }
      const bool clear = T.clearance_mm > 0 && !T.airway_distance_mm.data.empty();
      if (ld.support_exponent > 0 && !(ld.max_pull_mm > 0))
        throw UsageError("loads[" + std::to_string(li) + "] (target_surface): support_exponent needs max_pull_mm > 0 (the face pull it scales)");
      // Per particle: the sum of the unit directions to its lattice face neighbours of another label
      // (each pair once, to both ends with opposite signs); only with start fields.
      std::vector<double> face_dirs;
      if (morph) {
        const double face2 = 1.01 * model_.dl * model_.dl;
        face_dirs.assign(3 * n, 0.0);
        for_each_pair(model_.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
          if (ps.label[j] == ps.label[i]) return;
          const double r[3] = {model_.X[j] - model_.X[i], model_.Y[j] - model_.Y[i], model_.Z[j] - model_.Z[i]};
          const double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
          if (r2 > face2) return;
          const double len = std::sqrt(r2);
          for (int a = 0; a < 3; ++a) {
            face_dirs[3 * i + std::size_t(a)] += r[a] / len;
            face_dirs[3 * j + std::size_t(a)] -= r[a] / len;
          }
        });
      }
      for (std::size_t i = 0; i < n; ++i) {
        if (!take[i] || ps.surface[i] == kOpenSurface) continue;
        const std::size_t k = T.index_of(ps.label[i]);
        if (k == T.labels.size()) continue;
        // A particle on the body's surface has the consistent area vector of a unit pressure. One
        // inside the body but on the boundary of its own label (a tumor in a lung: a face
        // neighbour of another label) has the lattice's, dl^2 times the sum of the unit directions
        // to those neighbours, with that direction as its normal; it is pulled only with start
        // fields, and only where it lies on its label's own start surface (within one spacing), so
        // that the lung around an embedded tumor (inside the lung's filled surface) is not.
        double area = 0, nrm[3] = {ps.nx[i], ps.ny[i], ps.nz[i]};
        if (ps.surface[i]) {
          area = std::sqrt(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]);
        } else if (morph) {
          const double* lat = &face_dirs[3 * i];
          const double len = std::sqrt(lat[0] * lat[0] + lat[1] * lat[1] + lat[2] * lat[2]);
          if (len < 1e-9) continue;
          area = model_.dl * model_.dl * len;
          for (int a = 0; a < 3; ++a) nrm[a] = lat[a] / len;
        }
        if (!(area > 0)) continue;
        const GradientField* f0 = morph ? &packed_[T.labels.size() + k] : nullptr;
        double phi0_mm = 0;
        if (f0) {
          double g[3];
          phi0_mm = f0->at(ps.position(i), g);
        }
        if (!ps.surface[i] && phi0_mm < -ps.spacing_mm) continue;
        if (clear && sample_trilinear(T.airway_distance_mm, ps.position(i)) < T.clearance_mm) continue;
        tl.idx.push_back(std::uint32_t(i));
        tl.area.push_back(area);
        tl.depth.push_back(units::mm_to_si(double(ps.depth_mm[i])));
        tl.sdf.push_back(&packed_[k]);
        if (f0) {
          tl.sdf0.push_back(f0);
          tl.phi0.push_back(units::mm_to_si(phi0_mm));
        }
        for (std::size_t m = 0; m < tl.n_via; ++m) tl.via.push_back(&packed_[(2 + m) * T.labels.size() + k]);
        tl.nx.push_back(nrm[0]);
        tl.ny.push_back(nrm[1]);
        tl.nz.push_back(nrm[2]);
        if (!ps.surface[i]) ++tl.interface;
      }
      if (tl.idx.empty())
        throw UsageError("loads[" + std::to_string(li) + "] (target_surface): no surface particle has a label present in the target labels");
      if (ld.support_exponent > 0) {
        // The support cap: n_face, the median number density of the pulled body-surface particles
        // (a flat face's), and each particle's saturated pull scaled by (n_i / n_face)^p.
        const auto& ndens = model_.number_density;
        std::vector<double> nf;
        for (auto i : tl.idx)
          if (ps.surface[i]) nf.push_back(ndens[i]);
        if (nf.empty())
          for (auto i : tl.idx) nf.push_back(ndens[i]);
        std::nth_element(nf.begin(), nf.begin() + long(nf.size() / 2), nf.end());
        const double n_face = nf[nf.size() / 2];
        const double face = tl.k_pa_per_m * tl.max_pull_m * model_.dl * model_.dl;
        for (auto i : tl.idx) tl.max_force_n.push_back(face * std::pow(std::min(1.0, ndens[i] / n_face), ld.support_exponent));
      }
      if (ld.relief_ratio > 0) {
        if (!(ld.relief_ratio > scene_.min_stretch && 1 / ld.relief_ratio < scene_.max_stretch))
          throw UsageError("loads[" + std::to_string(li) + "] (target_surface): relief_ratio " + fmt(ld.relief_ratio) +
                           " must lie between the stability limits: above min_stretch " + fmt(scene_.min_stretch) +
                           " and with 1 / relief_ratio below max_stretch " + fmt(scene_.max_stretch));
        tl.relief_on = ld.relief_ratio;
        tl.relief_lo = scene_.min_stretch;
        tl.relief_hi = scene_.max_stretch;
        // Each pulled particle's row of the full neighbour list (model_.pairs holds each pair once).
        const NeighbourList full = full_rows(model_.pairs);
        tl.nb_start.assign(1, 0);
        for (auto i : tl.idx) {
          for (auto e = full.start[i]; e < full.start[i + 1]; ++e) {
            const auto j = full.index[e];
            const double rx = model_.X[j] - model_.X[i], ry = model_.Y[j] - model_.Y[i], rz = model_.Z[j] - model_.Z[i];
            tl.nb_index.push_back(j);
            tl.nb_inv_r02.push_back(float(1 / (rx * rx + ry * ry + rz * rz)));
          }
          tl.nb_start.push_back(tl.nb_index.size());
        }
        tl.relief.assign(tl.idx.size(), 1.0);
      }
      targets_.push_back(std::move(tl));
      continue;
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!take[i]) continue;
      if (ps.surface[i] == kOpenSurface && ld.type != "body_force") continue;  // cut tissue carries no surface load
      if (nl.per_mass) {
        nl.idx.push_back(std::uint32_t(i));
        nl.total_n += model_.mass[i] * accel_norm;
        continue;
      }
      const double A = std::sqrt(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]);
      if (!(A > 1e-9 * amax) && !(ld.type == "surface_traction" && ld.distribution == "area")) continue;
      if (ld.type == "surface_radial") {
        const auto& c = cen[ps.label[i]];
        double r[3] = {model_.X[i] - c[0] / c[3], model_.Y[i] - c[1] / c[3], model_.Z[i] - c[2] / c[3]};
        const double rl = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
        if (!(rl > 0)) continue;
        for (double& v : r) v /= rl;
        if (!ld.radial) {
          add(i, ld.magnitude * ax[i], ld.magnitude * ay[i], ld.magnitude * az[i]);
          continue;
        }
        const double w = ax[i] * r[0] + ay[i] * r[1] + az[i] * r[2];
        add(i, ld.magnitude * w * r[0], ld.magnitude * w * r[1], ld.magnitude * w * r[2]);
      } else if (ld.type == "bottom_pressure") {
        add(i, ld.magnitude * ax[i], ld.magnitude * ay[i], ld.magnitude * az[i]);
      } else if (ld.type == "surface_traction") {
        if (ld.distribution == "area") {
          if (!ps.surface[i]) continue;
          const double a = std::cbrt(model_.volume[i]) * std::cbrt(model_.volume[i]);
          add(i, ld.magnitude * a * ld.vector[0], ld.magnitude * a * ld.vector[1], ld.magnitude * a * ld.vector[2]);
        } else {
          add(i, ld.magnitude * tx[i], ld.magnitude * ty[i], ld.magnitude * tz[i]);
        }
      }
    }
    if (nl.idx.empty()) throw UsageError("loads[" + std::to_string(li) + "] (" + ld.type + ") applies to no particle");
    loads_.push_back(std::move(nl));
  }
}

GradientField::GradientField(const Volume<float>& f, const std::array<long, 3>& lo, const std::array<long, 3>& hi) : grid(f.grid) {
  const auto& src = f.grid;
  for (int a = 0; a < 3; ++a) grid.size[std::size_t(a)] = std::size_t(hi[std::size_t(a)] - lo[std::size_t(a)]);
  grid.origin = src.to_physical(double(lo[0]), double(lo[1]), double(lo[2]));
  v.resize(4 * grid.size[0] * grid.size[1] * grid.size[2]);
#pragma omp parallel for schedule(static)
  for (long k = lo[2]; k < hi[2]; ++k)
    for (long j = lo[1]; j < hi[1]; ++j)
      for (long i = lo[0]; i < hi[0]; ++i) {
        double di[3];  // per mm along each image axis of the source grid
        central_difference(f, i, j, k, di);
        float* o = &v[4 * grid.linear(std::size_t(i - lo[0]), std::size_t(j - lo[1]), std::size_t(k - lo[2]))];
        o[0] = f.at(std::size_t(i), std::size_t(j), std::size_t(k));
        for (int r = 0; r < 3; ++r) {
          double s = 0;
          for (int a = 0; a < 3; ++a) s += src.direction[std::size_t(r) * 3 + std::size_t(a)] * di[a];
          o[1 + r] = float(s);
        }
      }
}

double GradientField::at(const Vec3d& p, double* grad) const {
  const auto cell = trilinear_cell(grid, p);
  double acc[4] = {0, 0, 0, 0};
  for (int c = 0; c < 8; ++c) {
    const float* o = &v[4 * cell.voxel[c]];
    for (int q = 0; q < 4; ++q) acc[q] += cell.weight[c] * double(o[q]);
  }
  for (int r = 0; r < 3; ++r) grad[r] = acc[1 + r];
  return acc[0];
}

double Simulation::measure_omega_max(int iterations) {
  // Power iteration on M^-1 K (K by a directional difference of the internal force, rotations
  // included), from a fixed pseudo-random start: the highest discrete frequency of this particle
  // set, surfaces and mixed materials included.
  const Model& m = model_;
  const std::size_t n = m.n;
  const bool rot = form_->has_rotation();
  const int dof = rot ? 6 : 3;
  std::vector<double> v(std::size_t(dof) * n);
  std::uint64_t seed = 0x9e3779b97f4a7c15ULL;
  for (auto& a : v) {
    seed ^= seed << 13;
    seed ^= seed >> 7;
    seed ^= seed << 17;
    a = double(seed % 2000001) / 1e6 - 1;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (m.fixed_mask[i] == 7)
      for (int c = 0; c < dof; ++c) v[std::size_t(dof) * i + std::size_t(c)] = 0;
  // Mass-weighted coordinates: dx_i = eps xi_i / sqrt(m_i), dtheta_i = eps xi_i / sqrt(I_i).
  double lam = 0;
  const double eps = 1e-7 * m.dl * std::sqrt(m.mass[0]);
  // It runs on the simulation's own state and force buffer (no copies: the setup's peak memory),
  // which the constructor calls it on at rest in the reference configuration, and puts them back.
  State& s = state_;
  Forces& fo = f_;
  for (int it = 0; it < iterations; ++it) {
    double nn = 0;
    for (double a : v) nn += a * a;
    nn = std::sqrt(nn);
    if (!(nn > 0)) break;
    for (double& a : v) a /= nn;
    for (std::size_t i = 0; i < n; ++i) {
      const double* w = &v[std::size_t(dof) * i];
      const double cm = eps / std::sqrt(m.mass[i]);
      s.x[i] = m.X[i] + cm * w[0];
      s.y[i] = m.Y[i] + cm * w[1];
      s.z[i] = m.Z[i] + cm * w[2];
      if (rot) {
        const double ci = eps / std::sqrt(m.inertia_of(i));
        const double a = ci * w[3], b = ci * w[4], c = ci * w[5];
        const double q = std::sqrt(1 + 0.25 * (a * a + b * b + c * c));
        s.qw[i] = 1 / q;
        s.qx[i] = 0.5 * a / q;
        s.qy[i] = 0.5 * b / q;
        s.qz[i] = 0.5 * c / q;
      }
    }
    form_->forces(s, fo);
    double r = 0;
    for (std::size_t i = 0; i < n; ++i) {
      double* w = &v[std::size_t(dof) * i];
      const double cm = 1 / (eps * std::sqrt(m.mass[i]));
      double k[6] = {-fo.fx[i] * cm, -fo.fy[i] * cm, -fo.fz[i] * cm, 0, 0, 0};
      if (rot) {
        const double ci = 1 / (eps * std::sqrt(m.inertia_of(i)));
        k[3] = -fo.tx[i] * ci;
        k[4] = -fo.ty[i] * ci;
        k[5] = -fo.tz[i] * ci;
      }
      const bool fixed = m.fixed_mask[i] == 7;
      for (int c = 0; c < dof; ++c) {
        r += w[c] * k[c];
        w[c] = fixed ? 0 : k[c];
      }
    }
    lam = r;
  }
  s.x = m.X;
  s.y = m.Y;
  s.z = m.Z;
  if (rot) {
    std::fill(s.qw.begin(), s.qw.end(), 1.0);
    for (auto* q : {&s.qx, &s.qy, &s.qz}) std::fill(q->begin(), q->end(), 0.0);
  }
  fo.zero();
  return lam > 0 ? std::sqrt(lam) : 0;
}

void Simulation::choose_dt() {
  const std::string& in = scene_.integrator;
  // The lattice estimate of the formulation and the measured highest frequency of this set,
  // with a 10 % margin on the measurement (power iteration approaches it from below).
  dt_.omega_lattice = form_->omega_max(model_);
  dt_.omega_measured = measure_omega_max(model_.n > 200000 ? 30 : 60);
  dt_.omega_max = std::max(dt_.omega_lattice, 1.1 * dt_.omega_measured);
  dt_.elastic_limit_s = (in == "rk4" ? 2 * std::sqrt(2.0) : 2.0) / dt_.omega_max;
  dt_.viscous_limit_s = std::numeric_limits<double>::infinity();
  if (visc_ && in != "semi_implicit" && in != "relax")
    dt_.viscous_limit_s = (in == "rk4" ? 2.785 : 2.0) / visc_->max_rate();
  const double limit = std::min(dt_.elastic_limit_s, dt_.viscous_limit_s);
  const std::string which = dt_.viscous_limit_s < dt_.elastic_limit_s ? "viscous" : "elastic";
  double cp = 0, nu = 0, E = 0;
  for (const auto& m : model_.materials)
    if (m.c_p() > cp) { cp = m.c_p(); nu = m.poisson_ratio; E = m.youngs_modulus_pa; }
  if (scene_.dt_s > 0) {
    if (scene_.dt_s > limit)
      throw UsageError("integrator.dt_s = " + fmt(scene_.dt_s) + " s exceeds the " + which + " limit " + fmt(limit) +
                       " s of " + in + (which == "elastic" ? " set by E " + fmt(E) + " Pa, nu " + fmt(nu) + " (omega_max " +
                                                                 fmt(dt_.omega_max) + " rad/s)"
                                                           : " set by the viscosity"));
    dt_.dt_s = scene_.dt_s;
    dt_.limited_by = "user";
  } else {
    dt_.dt_s = scene_.safety * limit;
    dt_.limited_by = which;
  }
  if (in == "relax") {
    total_steps_ = scene_.relax_max_steps;
  } else {
    total_steps_ = std::max(1L, long(std::ceil(scene_.end_time_s / dt_.dt_s - 1e-9)));
    if (dt_.limited_by != "user") dt_.dt_s = scene_.end_time_s / double(total_steps_);
  }
}

namespace {
// The stiffness of a target load at time t: the profile moves the target (morph) or ramps the
// stiffness (no start fields).
inline double target_stiffness(const TargetLoad& tl, double t, double load_scale) {
  return load_scale * (tl.morph ? 1.0 : tl.profile.factor(t)) * tl.k_pa_per_m;
}
// The pull acts where the direction to the target agrees with the particle's own outward normal
// (within 60 degrees); a particle without a normal is pulled regardless.
inline bool target_direction_ok(const TargetLoad& tl, std::size_t q, const double* g) {
  const double nn = tl.nx[q] * tl.nx[q] + tl.ny[q] * tl.ny[q] + tl.nz[q] * tl.nz[q];
  return nn < 1e-12 || g[0] * tl.nx[q] + g[1] * tl.ny[q] + g[2] * tl.nz[q] >= 0.5 * std::sqrt(nn);
}
// The strain relief of each pulled particle in state st, from its own pairs (see TargetLoad::relief_on):
// 1 while every pair is within [r_on, 1 / r_on] of its reference length, falling linearly to 0 at
// the stability limits.
void update_relief(const TargetLoad& tl, const State& st) {
  const double r_on = tl.relief_on, s_on = 1 / r_on;
  for_each_particle(tl.idx.size(), [&](std::size_t q) {
    const auto i = tl.idx[q];
    double lo2 = 1e300, hi2 = 0;
    for (auto e = tl.nb_start[q]; e < tl.nb_start[q + 1]; ++e) {
      const auto j = tl.nb_index[e];
      const double rx = st.x[j] - st.x[i], ry = st.y[j] - st.y[i], rz = st.z[j] - st.z[i];
      const double r2 = (rx * rx + ry * ry + rz * rz) * double(tl.nb_inv_r02[e]);
      lo2 = std::min(lo2, r2);
      hi2 = std::max(hi2, r2);
    }
    double a = 1;
    if (hi2 > 0) {
      if (lo2 < r_on * r_on) a = std::min(a, (std::sqrt(lo2) - tl.relief_lo) / (r_on - tl.relief_lo));
      if (hi2 > s_on * s_on) a = std::min(a, (tl.relief_hi - std::sqrt(hi2)) / (tl.relief_hi - s_on));
    }
    tl.relief[q] = std::clamp(a, 0.0, 1.0);
  });
}
// The pull of target load entry q at stiffness k (N): f = -k (d - d*) |A| grad d / |grad d| (see
// TargetLoad), s the load's profile at the time (morph: how far the target has moved; the caller
// evaluates it once for all entries). False where it does not act.
inline bool target_pull(const TargetLoad& tl, std::size_t q, const State& st, double s, double k, double* f,
                        double* residual_mm = nullptr) {
  const auto i = tl.idx[q];
  const Vec3d p{units::si_to_mm(st.x[i]), units::si_to_mm(st.y[i]), units::si_to_mm(st.z[i])};
  double g[3];
  double d = tl.sdf[q]->at(p, g);
  double want = -units::si_to_mm(tl.depth[q]);
  if (tl.morph) {
    double g0[3];
    double w = s;
    Vec3d y = p;
    if (tl.path) {
      // y = psi_s(p): the start point that s u carries to p.
      for (int it = 0; it < 4; ++it) {
        const auto u = sample_vector(*tl.path, y);
        for (int a = 0; a < 3; ++a) y[std::size_t(a)] = p[std::size_t(a)] - s * u[std::size_t(a)];
      }
      w = s * s * s * s;
    }
    const GradientField* from = tl.sdf0[q];
    if (tl.n_via) {
      // Leg k of the m + 1 from the start through the via targets to the end: its two ends blended.
      const double S = s * double(tl.n_via + 1);
      const std::size_t leg = std::min(std::size_t(std::max(0.0, S)), tl.n_via);
      w = std::clamp(S - double(leg), 0.0, 1.0);
      if (leg > 0) from = tl.via[q * tl.n_via + leg - 1];
      if (leg < tl.n_via) d = tl.via[q * tl.n_via + leg]->at(p, g);
    }
    const double d0 = from->at(y, g0);
    d = (1 - w) * d0 + w * d;
    for (int a = 0; a < 3; ++a) g[a] = (1 - w) * g0[a] + w * g[a];
    want = units::si_to_mm(tl.phi0[q]);
  }
  const double gl = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  if (!(gl > 0)) return false;
  for (double& a : g) a /= gl;
  if (!target_direction_ok(tl, q, g)) return false;
  if (residual_mm) *residual_mm = std::fabs(d - want);
  double gap = units::mm_to_si(d - want);
  if (tl.max_pull_m > 0) gap = std::clamp(gap, -tl.max_pull_m, tl.max_pull_m);
  double c = -k * gap * tl.area[q];
  if (!tl.max_force_n.empty()) c = std::clamp(c, -tl.max_force_n[q], tl.max_force_n[q]);
  if (tl.relief_on > 0) c *= tl.relief[q];  // (update_relief ran on this state)
  for (int a = 0; a < 3; ++a) f[a] = c * g[a];
  return true;
}
}  // namespace

void Simulation::add_external(const State& s, double t, Forces& f) const {
  for (const auto& tl : targets_) {
    const double k = target_stiffness(tl, t, load_scale_);
    if (k == 0) continue;
    if (tl.relief_on > 0) update_relief(tl, s);
    const double at = tl.profile.factor(t);
    // Each entry is a different particle: the entries run side by side.
    for_each_particle(tl.idx.size(), [&](std::size_t q) {
      double fp[3];
      if (!target_pull(tl, q, s, at, k, fp)) return;
      const auto i = tl.idx[q];
      f.fx[i] += fp[0];
      f.fy[i] += fp[1];
      f.fz[i] += fp[2];
    });
  }
  for (const auto& l : loads_) {
    const double k = load_scale_ * l.profile.factor(t);
    if (k == 0) continue;
    for (std::size_t q = 0; q < l.idx.size(); ++q) {
      const auto i = l.idx[q];
      double fq[3];
      l.force(model_.mass, q, fq);
      f.fx[i] += k * fq[0];
      f.fy[i] += k * fq[1];
      f.fz[i] += k * fq[2];
    }
  }
}

Simulation::TargetResidual Simulation::target_residual() const {
  TargetResidual r;
  std::vector<double> d;
  for (const auto& tl : targets_) {
    r.particles += tl.idx.size();
    r.interface += tl.interface;
    if (tl.relief_on > 0) update_relief(tl, state_);
    const double at = tl.profile.factor(state_.t);
    for (std::size_t q = 0; q < tl.idx.size(); ++q) {
      double f[3], res = 0;
      if (target_pull(tl, q, state_, at, 1.0, f, &res)) d.push_back(res);
    }
  }
  r.acting = d.size();
  if (d.empty()) return r;
  std::sort(d.begin(), d.end());
  for (double x : d) r.mean_mm += x;
  r.mean_mm /= double(d.size());
  r.p95_mm = d[std::min(d.size() - 1, std::size_t(0.95 * double(d.size())))];
  r.max_mm = d.back();
  return r;
}

double Simulation::external_power(const State& s, double t) const {
  double p = 0;
  for (const auto& tl : targets_) {
    const double k = target_stiffness(tl, t, load_scale_);
    if (tl.relief_on > 0) update_relief(tl, s);
    const double at = tl.profile.factor(t);
    p += sum_over_particles(tl.idx.size(), [&](std::size_t q) {
      double fp[3];
      if (!target_pull(tl, q, s, at, k, fp)) return 0.0;
      const auto i = tl.idx[q];
      return fp[0] * s.vx[i] + fp[1] * s.vy[i] + fp[2] * s.vz[i];
    });
  }
  for (const auto& l : loads_) {
    const double k = load_scale_ * l.profile.factor(t);
    for (std::size_t q = 0; q < l.idx.size(); ++q) {
      const auto i = l.idx[q];
      double fq[3];
      l.force(model_.mass, q, fq);
      p += k * (fq[0] * s.vx[i] + fq[1] * s.vy[i] + fq[2] * s.vz[i]);
    }
  }
  return p;
}

void Simulation::total_forces(const State& s, double t, Forces& f, bool with_viscosity) {
  form_->forces(s, f);
  if (with_viscosity && visc_) last_visc_power_ = visc_->add_forces(s, f);
  add_external(s, t, f);
}

void Simulation::kick(State& s, const Forces& f, double dt) const {
  const Model& m = model_;
  const bool rot = s.has_rotation();
  for_each_particle(m.n, [&](std::size_t i) {
    const std::uint8_t fm = m.fixed_mask[i];
    const double c = dt / m.mass[i];
    if (!(fm & 1)) s.vx[i] += c * f.fx[i];
    if (!(fm & 2)) s.vy[i] += c * f.fy[i];
    if (!(fm & 4)) s.vz[i] += c * f.fz[i];
    if (rot && fm != 7) {
      const double ci = dt / m.inertia_of(i);
      s.wx[i] += ci * f.tx[i];
      s.wy[i] += ci * f.ty[i];
      s.wz[i] += ci * f.tz[i];
    }
  });
}

void Simulation::drift(State& s, double dt) {
  for_each_particle(model_.n, [&](std::size_t i) {
    s.x[i] += dt * s.vx[i];
    s.y[i] += dt * s.vy[i];
    s.z[i] += dt * s.vz[i];
  });
  drift_rotations(s, dt);
  apply_constraints(s);
}

void Simulation::drift_rotations(State& s, double dt) const {
  if (!s.has_rotation()) return;
  for_each_particle(model_.n, [&](std::size_t i) {
    rotate_quaternion(s.qw[i], s.qx[i], s.qy[i], s.qz[i], s.wx[i], s.wy[i], s.wz[i], dt);
  });
}

void Simulation::apply_constraints(State& s) {
  // Prescribed displacements: x = X + s(t) u, v = s'(t) u at the time of the new state; the work
  // of the last forces on them over the correction is booked like the rib cage's.
  for (const auto& pr : prescribed_) {
    const double t = t_next_, h = 1e-6 * std::max(1.0, scene_.end_time_s);
    const double f = pr.profile.factor(t);
    const double df = (pr.profile.factor(t + h) - pr.profile.factor(std::max(0.0, t - h))) / (t + h - std::max(0.0, t - h));
    double work = 0;
    for (std::size_t q = 0; q < pr.idx.size(); ++q) {
      const auto i = pr.idx[q];
      const double nx = model_.X[i] + f * pr.ux[q], ny = model_.Y[i] + f * pr.uy[q], nz = model_.Z[i] + f * pr.uz[q];
      const Forces& F = *last_forces_;
      if (F.fx.size() == model_.n) work += F.fx[i] * (nx - s.x[i]) + F.fy[i] * (ny - s.y[i]) + F.fz[i] * (nz - s.z[i]);
      s.x[i] = nx;
      s.y[i] = ny;
      s.z[i] = nz;
      s.vx[i] = df * pr.ux[q];
      s.vy[i] = df * pr.uy[q];
      s.vz[i] = df * pr.uz[q];
    }
    constraint_work_ -= work;
  }
  // Rib cage (spec 9): after the drift, clamp the LR and AP displacement and zero the velocity
  // component that points further out. No penalty forces, so dt is unaffected. The projection is
  // not an energy-neutral operation: the work of the last forces over the position correction is
  // booked as constraint work, the kinetic energy removed as dissipated, so the energy balance
  // still closes.
  double work = 0, lost = 0;
  for (const auto& rc : cages_) {
    for (auto i : rc.idx) {
      const double ux = s.x[i] - model_.X[i], uy = s.y[i] - model_.Y[i];
      const double m = model_.mass[i];
      if (ux > rc.cap_x || ux < -rc.cap_x) {
        const double nx = model_.X[i] + (ux > 0 ? rc.cap_x : -rc.cap_x);
        work += last_forces_->fx[i] * (nx - s.x[i]);
        s.x[i] = nx;
        if (s.vx[i] * ux > 0) { lost += 0.5 * m * s.vx[i] * s.vx[i]; s.vx[i] = 0; }
      }
      if (uy > rc.cap_y || uy < -rc.cap_y) {
        const double ny = model_.Y[i] + (uy > 0 ? rc.cap_y : -rc.cap_y);
        work += last_forces_->fy[i] * (ny - s.y[i]);
        s.y[i] = ny;
        if (s.vy[i] * uy > 0) { lost += 0.5 * m * s.vy[i] * s.vy[i]; s.vy[i] = 0; }
      }
    }
  }
  constraint_work_ -= work;
  dissipated_ += lost;
}

void Simulation::step_symplectic(bool verlet) {
  State& s = state_;
  const double dt = dt_.dt_s;
  if (!verlet) {
    total_forces(s, s.t, f_, true);
    kick(s, f_, dt);
  } else {
    if (!f_valid_) total_forces(s, s.t, f_, true);
    kick(s, f_, 0.5 * dt);
  }
  drift(s, dt);
  if (verlet) {
    total_forces(s, s.t + dt, f_, true);
    kick(s, f_, 0.5 * dt);
    f_valid_ = true;
  }
  if (visc_) dissipated_ -= last_visc_power_ * dt;
}

void Simulation::step_semi_implicit() {
  State& s = state_;
  const double dt = dt_.dt_s;
  total_forces(s, s.t, f_, false);
  kick(s, f_, dt);
  if (visc_) {
    visc_->implicit_update(s, dt, scene_.viscosity_tolerance);
    dissipated_ += visc_->last_dissipation();
  }
  drift(s, dt);
}

void Simulation::step_rk4() {
  // Classical RK4 on (x, v, q, w); quaternions renormalised at every stage (spec 1.3 item 8).
  const double dt = dt_.dt_s;
  const State y0 = state_;
  const Model& m = model_;
  const bool rot = y0.has_rotation();
  const std::size_t n = m.n;
  struct Deriv {
    std::vector<double> dx, dy, dz, dvx, dvy, dvz, dqw, dqx, dqy, dqz, dwx, dwy, dwz;
  };
  if (f2_.fx.size() != n) f2_.resize(n, rot);
  auto derivative = [&](const State& s, double t, Deriv& d) {
    total_forces(s, t, f2_, true);
    d.dx = s.vx;
    d.dy = s.vy;
    d.dz = s.vz;
    d.dvx.resize(n);
    d.dvy.resize(n);
    d.dvz.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint8_t fm = m.fixed_mask[i];
      d.dvx[i] = (fm & 1) ? 0 : f2_.fx[i] / m.mass[i];
      d.dvy[i] = (fm & 2) ? 0 : f2_.fy[i] / m.mass[i];
      d.dvz[i] = (fm & 4) ? 0 : f2_.fz[i] / m.mass[i];
    }
    if (rot) {
      d.dqw.resize(n);
      d.dqx.resize(n);
      d.dqy.resize(n);
      d.dqz.resize(n);
      d.dwx.resize(n);
      d.dwy.resize(n);
      d.dwz.resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        // dq/dt = 1/2 (0, w) (x) q
        const double wx = s.wx[i], wy = s.wy[i], wz = s.wz[i];
        d.dqw[i] = 0.5 * (-wx * s.qx[i] - wy * s.qy[i] - wz * s.qz[i]);
        d.dqx[i] = 0.5 * (wx * s.qw[i] + wy * s.qz[i] - wz * s.qy[i]);
        d.dqy[i] = 0.5 * (-wx * s.qz[i] + wy * s.qw[i] + wz * s.qx[i]);
        d.dqz[i] = 0.5 * (wx * s.qy[i] - wy * s.qx[i] + wz * s.qw[i]);
        const bool fixed = m.fixed_mask[i] == 7;
        d.dwx[i] = fixed ? 0 : f2_.tx[i] / m.inertia_of(i);
        d.dwy[i] = fixed ? 0 : f2_.ty[i] / m.inertia_of(i);
        d.dwz[i] = fixed ? 0 : f2_.tz[i] / m.inertia_of(i);
      }
    }
    return last_visc_power_;
  };
  auto advance = [&](const State& base, const Deriv& d, double h, State& out) {
    out = base;
    for (std::size_t i = 0; i < n; ++i) {
      out.x[i] += h * d.dx[i];
      out.y[i] += h * d.dy[i];
      out.z[i] += h * d.dz[i];
      out.vx[i] += h * d.dvx[i];
      out.vy[i] += h * d.dvy[i];
      out.vz[i] += h * d.dvz[i];
      if (rot) {
        out.qw[i] += h * d.dqw[i];
        out.qx[i] += h * d.dqx[i];
        out.qy[i] += h * d.dqy[i];
        out.qz[i] += h * d.dqz[i];
        const double inv = 1 / std::sqrt(out.qw[i] * out.qw[i] + out.qx[i] * out.qx[i] + out.qy[i] * out.qy[i] + out.qz[i] * out.qz[i]);
        out.qw[i] *= inv;
        out.qx[i] *= inv;
        out.qy[i] *= inv;
        out.qz[i] *= inv;
        out.wx[i] += h * d.dwx[i];
        out.wy[i] += h * d.dwy[i];
        out.wz[i] += h * d.dwz[i];
      }
    }
  };
  Deriv k1, k2, k3, k4;
  State tmp;
  const double p1 = derivative(y0, y0.t, k1);
  advance(y0, k1, 0.5 * dt, tmp);
  const double p2 = derivative(tmp, y0.t + 0.5 * dt, k2);
  advance(y0, k2, 0.5 * dt, tmp);
  const double p3 = derivative(tmp, y0.t + 0.5 * dt, k3);
  advance(y0, k3, dt, tmp);
  const double p4 = derivative(tmp, y0.t + dt, k4);
  State& s = state_;
  auto comb = [&](std::vector<double>& v, const std::vector<double>& a, const std::vector<double>& b,
                  const std::vector<double>& c, const std::vector<double>& d) {
    for (std::size_t i = 0; i < n; ++i) v[i] += dt / 6 * (a[i] + 2 * b[i] + 2 * c[i] + d[i]);
  };
  comb(s.x, k1.dx, k2.dx, k3.dx, k4.dx);
  comb(s.y, k1.dy, k2.dy, k3.dy, k4.dy);
  comb(s.z, k1.dz, k2.dz, k3.dz, k4.dz);
  comb(s.vx, k1.dvx, k2.dvx, k3.dvx, k4.dvx);
  comb(s.vy, k1.dvy, k2.dvy, k3.dvy, k4.dvy);
  comb(s.vz, k1.dvz, k2.dvz, k3.dvz, k4.dvz);
  if (rot) {
    comb(s.qw, k1.dqw, k2.dqw, k3.dqw, k4.dqw);
    comb(s.qx, k1.dqx, k2.dqx, k3.dqx, k4.dqx);
    comb(s.qy, k1.dqy, k2.dqy, k3.dqy, k4.dqy);
    comb(s.qz, k1.dqz, k2.dqz, k3.dqz, k4.dqz);
    comb(s.wx, k1.dwx, k2.dwx, k3.dwx, k4.dwx);
    comb(s.wy, k1.dwy, k2.dwy, k3.dwy, k4.dwy);
    comb(s.wz, k1.dwz, k2.dwz, k3.dwz, k4.dwz);
    for (std::size_t i = 0; i < n; ++i) {
      const double inv = 1 / std::sqrt(s.qw[i] * s.qw[i] + s.qx[i] * s.qx[i] + s.qy[i] * s.qy[i] + s.qz[i] * s.qz[i]);
      s.qw[i] *= inv;
      s.qx[i] *= inv;
      s.qy[i] *= inv;
      s.qz[i] *= inv;
    }
  }
  // RK4 fills f2_ (its stages' forces), not f_: the constraints book their work with the last stage's.
  last_forces_ = &f2_;
  apply_constraints(s);
  last_forces_ = &f_;
  if (visc_) dissipated_ -= dt / 6 * (p1 + 2 * p2 + 2 * p3 + p4);
}

void Simulation::step_relax() {
  // Dynamic relaxation with adaptive viscous damping (Papadrakakis 1981; spec 6.2): the loads at
  // their final value, damped symplectic steps v <- ((1 - c dt/2) v + dt a) / (1 + c dt/2), and
  // c = 2 omega_min with omega_min^2 from the Rayleigh quotient of the last increment,
  // -dx.df / dx.M dx. (Kinetic damping, zeroing velocities at kinetic-energy peaks, pumps energy
  // into the highest modes of symplectic Euler at omega dt ~ 1 and was dropped.)
  State& s = state_;
  const Model& m = model_;
  const double dt = dt_.dt_s;
  const double tend = scene_.end_time_s;
  // The external force alone (dead loads and target pulls alike) is the reference of the
  // residual; added to the internal force it is the total.
  if (f2_.fx.size() != m.n) f2_.resize(m.n, false);
  std::fill(f2_.fx.begin(), f2_.fx.end(), 0.0);
  std::fill(f2_.fy.begin(), f2_.fy.end(), 0.0);
  std::fill(f2_.fz.begin(), f2_.fz.end(), 0.0);
  add_external(s, tend, f2_);
  form_->forces(s, f_);
  double res = 0, load = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    load += f2_.fx[i] * f2_.fx[i] + f2_.fy[i] * f2_.fy[i] + f2_.fz[i] * f2_.fz[i];
    f_.fx[i] += f2_.fx[i];
    f_.fy[i] += f2_.fy[i];
    f_.fz[i] += f2_.fz[i];
  }
  for (auto i : free_) {
    const std::uint8_t fm = m.fixed_mask[i];
    if (!(fm & 1)) res += f_.fx[i] * f_.fx[i];
    if (!(fm & 2)) res += f_.fy[i] * f_.fy[i];
    if (!(fm & 4)) res += f_.fz[i] * f_.fz[i];
  }
  residual_ = load > 0 ? std::sqrt(res / load) : std::sqrt(res);
  if (residual_ < scene_.relax_tolerance && s.step > 0) { relax_done_ = true; return; }
  if (relax_prev_x_.empty()) {
    relax_c_ = 0.1 * dt_.omega_max;
  } else {
    double num = 0, den = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      const double dx = s.x[i] - relax_prev_x_[3 * i], dy = s.y[i] - relax_prev_x_[3 * i + 1], dz = s.z[i] - relax_prev_x_[3 * i + 2];
      num -= dx * (f_.fx[i] - relax_prev_f_[3 * i]) + dy * (f_.fy[i] - relax_prev_f_[3 * i + 1]) + dz * (f_.fz[i] - relax_prev_f_[3 * i + 2]);
      den += m.mass[i] * (dx * dx + dy * dy + dz * dz);
    }
    if (den > 0 && num > 0) relax_c_ = std::min(2 * std::sqrt(num / den), 2 * dt_.omega_max);
  }
  relax_prev_x_.resize(3 * m.n);
  relax_prev_f_.resize(3 * m.n);
  for (std::size_t i = 0; i < m.n; ++i) {
    relax_prev_x_[3 * i] = s.x[i];
    relax_prev_x_[3 * i + 1] = s.y[i];
    relax_prev_x_[3 * i + 2] = s.z[i];
    relax_prev_f_[3 * i] = f_.fx[i];
    relax_prev_f_[3 * i + 1] = f_.fy[i];
    relax_prev_f_[3 * i + 2] = f_.fz[i];
  }
  const double a = (1 - 0.5 * relax_c_ * dt) / (1 + 0.5 * relax_c_ * dt), b = dt / (1 + 0.5 * relax_c_ * dt);
  const bool rot = s.has_rotation();
  for_each_particle(m.n, [&](std::size_t i) {
    const std::uint8_t fm = m.fixed_mask[i];
    s.vx[i] = (fm & 1) ? 0 : a * s.vx[i] + b * f_.fx[i] / m.mass[i];
    s.vy[i] = (fm & 2) ? 0 : a * s.vy[i] + b * f_.fy[i] / m.mass[i];
    s.vz[i] = (fm & 4) ? 0 : a * s.vz[i] + b * f_.fz[i] / m.mass[i];
    if (rot && fm != 7) {
      s.wx[i] = a * s.wx[i] + b * f_.tx[i] / m.inertia_of(i);
      s.wy[i] = a * s.wy[i] + b * f_.ty[i] / m.inertia_of(i);
      s.wz[i] = a * s.wz[i] + b * f_.tz[i] / m.inertia_of(i);
    }
    s.x[i] += dt * s.vx[i];
    s.y[i] += dt * s.vy[i];
    s.z[i] += dt * s.vz[i];
  });
  drift_rotations(s, dt);
  apply_constraints(s);
}

void Simulation::step() {
  // The full team is the caller's setting now (a stage's --threads, a bench row's).
  if (omp_get_max_threads() != tuner_.max_threads()) tuner_.reset(omp_get_max_threads());
  const int full = tuner_.max_threads(), team = tuner_.threads();
  if (team != full) omp_set_num_threads(team);
  const auto t0 = std::chrono::steady_clock::now();
  struct Restore {  // the full team again, also when the watch throws
    int full;
    bool changed;
    ~Restore() {
      if (changed) omp_set_num_threads(full);
    }
  } restore{full, team != full};
  step_body();
  tuner_.record(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

void Simulation::step_body() {
  const std::string& in = scene_.integrator;
  // The power at the start of this step is the one at the end of the last (same state and time).
  const double p_before = power_valid_ && last_power_t_ == state_.t ? last_power_ : external_power(state_, state_.t);
  t_next_ = in == "relax" ? scene_.end_time_s : state_.t + dt_.dt_s;
  if (in == "symplectic_euler") step_symplectic(false);
  else if (in == "velocity_verlet") step_symplectic(true);
  else if (in == "semi_implicit") step_semi_implicit();
  else if (in == "rk4") step_rk4();
  else if (in == "relax") {
    step_relax();
    if (relax_done_) return;
  }
  const double tnew = in == "relax" ? scene_.end_time_s : state_.t + dt_.dt_s;
  last_power_ = external_power(state_, tnew);
  last_power_t_ = tnew;
  power_valid_ = true;
  work_ += 0.5 * dt_.dt_s * (p_before + last_power_);
  if (in != "relax") state_.t += dt_.dt_s;
  ++state_.step;
  // The watch every 10 steps, pairs included (one pass over the pairs, about 1 % of 10 steps), so
  // that a fold is reported at the step it happens, not at the next frame.
  if (state_.step % 10 == 0) check_state(true);
}

void Simulation::check_state(bool pairs) {
  const State& s = state_;
  const Model& m = model_;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !std::isfinite(s.z[i]) || !std::isfinite(s.vx[i]) ||
        !std::isfinite(s.vy[i]) || !std::isfinite(s.vz[i]))
      throw NumericalError("step " + std::to_string(s.step) + " (t " + fmt(s.t) + " s): particle " + std::to_string(i) +
                           " has a non-finite position or velocity: the run blew up (dt " + fmt(dt_.dt_s) +
                           " s too large for the material, or a load too large)");
  }
  if (!pairs) return;
  PairExtremes ex;
  ex.t = s.t;
  for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
    const double rx = s.x[j] - s.x[i], ry = s.y[j] - s.y[i], rz = s.z[j] - s.z[i];
    const double ax = m.X[j] - m.X[i], ay = m.Y[j] - m.Y[i], az = m.Z[j] - m.Z[i];
    const double ratio = std::sqrt((rx * rx + ry * ry + rz * rz) / (ax * ax + ay * ay + az * az));
    if (ratio < ex.min_ratio) { ex.min_ratio = ratio; ex.min_i = i; ex.min_j = j; }
    if (ratio > ex.max_ratio) { ex.max_ratio = ratio; ex.max_i = i; ex.max_j = j; }
    if (ratio > scene_.max_stretch || ratio < scene_.min_stretch) {
      // Where it is (reference positions, mm, patient frame: find them in the particle file).
      auto at = [&](std::size_t k) {
        char b[96];
        std::snprintf(b, sizeof b, "(%.1f, %.1f, %.1f) mm", units::si_to_mm(m.X[k]), units::si_to_mm(m.Y[k]), units::si_to_mm(m.Z[k]));
        return std::string(b);
      };
      std::string why = "the load is too large for the material, or the run is unstable";
      if (!targets_.empty())
        why += "; with target_surface, tissue thinner than the distance its surface moves can fold (try a coarser spacing, "
               "relief_ratio 0.8 in the load if it has none, a smaller max_pull_mm, or support_exponent 2: "
               "pipeline/scenes/surface_driven_capped.json)";
      throw NumericalError("step " + std::to_string(s.step) + " (t " + fmt(s.t) + " s): the pair of particles " +
                           std::to_string(i) + " at " + at(i) + " and " + std::to_string(j) + " at " + at(j) + " is " +
                           (ratio > 1 ? "stretched" : "compressed") + " to " + fmt(ratio) +
                           " of its reference length (limit " + fmt(ratio > 1 ? scene_.max_stretch : scene_.min_stretch) + "): " + why);
    }
  });
  extremes_ = ex;
}

Energies Simulation::energies() {
  Energies e;
  const State& s = state_;
  const Model& m = model_;
  e.kinetic = sum_over_particles(m.n, [&](std::size_t i) {
    double k = m.mass[i] * (s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i]);
    if (s.has_rotation()) k += m.inertia_of(i) * (s.wx[i] * s.wx[i] + s.wy[i] * s.wy[i] + s.wz[i] * s.wz[i]);
    return 0.5 * k;
  });
  e.strain = form_->strain_energy(s);
  e.external_work = work_;
  e.constraint_work = constraint_work_;
  e.dissipated = dissipated_;
  return e;
}

namespace {
template <typename T>
void put(std::vector<char>& b, const T& v) {
  const char* p = reinterpret_cast<const char*>(&v);
  b.insert(b.end(), p, p + sizeof(T));
}
void put_vec(std::vector<char>& b, const std::vector<double>& v) {
  put(b, std::uint64_t(v.size()));
  const char* p = reinterpret_cast<const char*>(v.data());
  b.insert(b.end(), p, p + v.size() * sizeof(double));
}
template <typename T>
void get(const std::vector<char>& b, std::size_t& o, T& v) {
  if (o + sizeof(T) > b.size()) throw InputError("checkpoint: truncated");
  std::memcpy(&v, b.data() + o, sizeof(T));
  o += sizeof(T);
}
void get_vec(const std::vector<char>& b, std::size_t& o, std::vector<double>& v) {
  std::uint64_t n;
  get(b, o, n);
  if (o + n * sizeof(double) > b.size()) throw InputError("checkpoint: truncated");
  v.resize(n);
  std::memcpy(v.data(), b.data() + o, n * sizeof(double));
  o += n * sizeof(double);
}
}  // namespace

std::vector<char> Simulation::save() const {
  std::vector<char> b;
  const char magic[8] = {'L', 'M', 'P', 'S', 'C', 'K', 'P', '3'};
  b.insert(b.end(), magic, magic + 8);
  put(b, std::uint64_t(model_.n));
  put(b, state_.t);
  put(b, state_.step);
  put(b, work_);
  put(b, dissipated_);
  put(b, residual_);
  put(b, std::uint8_t(relax_done_));
  put(b, std::uint8_t(f_valid_));
  put(b, relax_c_);
  put(b, constraint_work_);
  for (const auto* v : {&state_.x, &state_.y, &state_.z, &state_.vx, &state_.vy, &state_.vz, &state_.qw, &state_.qx,
                        &state_.qy, &state_.qz, &state_.wx, &state_.wy, &state_.wz, &f_.fx, &f_.fy, &f_.fz, &f_.tx, &f_.ty, &f_.tz,
                        &relax_prev_x_, &relax_prev_f_})
    put_vec(b, *v);
  put_vec(b, visc_ ? visc_->warm_start() : std::vector<double>());
  put_vec(b, visc_ ? visc_->warm_start_before() : std::vector<double>());
  return b;
}

void Simulation::load(const std::vector<char>& b) {
  if (b.size() >= 8 && std::memcmp(b.data(), "LMPSCKP1", 8) == 0)
    throw InputError("checkpoint: written by an older lungmps (format 1, before the viscosity warm start); run again without --resume");
  if (b.size() >= 8 && std::memcmp(b.data(), "LMPSCKP2", 8) == 0)
    throw InputError("checkpoint: written by an older lungmps (format 2, before the extrapolated viscosity warm start); run again without --resume");
  if (b.size() < 8 || std::memcmp(b.data(), "LMPSCKP3", 8) != 0) throw InputError("checkpoint: not a lungmps checkpoint");
  std::size_t o = 8;
  power_valid_ = false;
  std::uint64_t n;
  get(b, o, n);
  if (n != model_.n) throw InputError("checkpoint: holds " + std::to_string(n) + " particles, the model has " + std::to_string(model_.n));
  get(b, o, state_.t);
  get(b, o, state_.step);
  get(b, o, work_);
  get(b, o, dissipated_);
  get(b, o, residual_);
  std::uint8_t rd, fv;
  get(b, o, rd);
  get(b, o, fv);
  relax_done_ = rd;
  f_valid_ = fv;
  get(b, o, relax_c_);
  get(b, o, constraint_work_);
  for (auto* v : {&state_.x, &state_.y, &state_.z, &state_.vx, &state_.vy, &state_.vz, &state_.qw, &state_.qx, &state_.qy,
                  &state_.qz, &state_.wx, &state_.wy, &state_.wz, &f_.fx, &f_.fy, &f_.fz, &f_.tx, &f_.ty, &f_.tz,
                  &relax_prev_x_, &relax_prev_f_})
    get_vec(b, o, *v);
  std::vector<double> warm, warm_before;
  get_vec(b, o, warm);
  get_vec(b, o, warm_before);
  for (const auto* w : {&warm, &warm_before})
    if (!w->empty() && w->size() != 3 * model_.n) throw InputError("checkpoint: the viscosity warm start has the wrong size");
  if (visc_) visc_->set_warm_start(std::move(warm), std::move(warm_before));
}

}  // namespace lungmps::solver
