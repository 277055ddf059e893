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
#include "solver/loads/nodal_load.hpp"
#include "solver/region.hpp"
#include "solver/registry.hpp"

namespace lungmps::solver {

namespace {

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

Simulation::Simulation(const ParticleSet& ps, const SceneConfig& scene, const TargetSurfaces* targets, const VectorVolume* displacement_mm)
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
  for (auto& m : mats)
    if (m.ct_stiffness_optional && ps.hu.empty()) m.ct_stiffness_exponent = 0;  // no HU: the material stays uniform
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
      const Material base = mats[std::size_t(m)];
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
  integrator_ = make_integrator(scene_);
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
  build_parts(ps, targets, displacement_mm);
  choose_step();
}

std::vector<double> Simulation::spring_rates() const {
  std::vector<double> rate(model_.n, 0.0);
  for (const auto& l : loads_) l->add_stiffness_rates(model_, rate);
  if (std::all_of(rate.begin(), rate.end(), [](double r) { return r == 0; })) rate.clear();
  return rate;
}

void Simulation::choose_step() {
  // The loads' springs at the current scale enter the time step (timestep.hpp).
  std::vector<double> rate = spring_rates();
  for (double& r : rate) r *= std::fabs(load_scale_);
  dt_ = choose_time_step(model_, *form_, visc_.get(), *integrator_, scene_, state_, f_, rate.empty() ? nullptr : &rate, total_steps_);
}

void Simulation::set_load_scale(double s) {
  const bool again = s != load_scale_ && state_.step == 0 && !spring_rates().empty();
  load_scale_ = s;
  power_valid_ = false;
  integrator_->forces_changed();
  // A spring-like load scaled is a stiffer or softer spring: before the first step, the step follows.
  if (again) choose_step();
}

Simulation::~Simulation() = default;

std::size_t Simulation::prescribed_particles() const {
  std::size_t k = 0;
  for (const auto& c : constraints_) k += c->prescribed();
  return k;
}

void Simulation::build_parts(const ParticleSet& ps, const TargetSurfaces* targets, const VectorVolume* displacement_mm) {
  const RegionSelector region(ps);
  // The loads' consistent nodal forces are computed on this state and force buffer at rest (the
  // setup's peak memory); the basis puts the model's materials back when it goes.
  NodalBasis basis(model_, scene_, state_, f_);
  std::shared_ptr<PackedTargets> packed;
  auto context = [&](const std::string& where) {
    return BuildContext{ps, model_, scene_, region, basis, targets, displacement_mm, packed, where};
  };
  for (std::size_t c = 0; c < scene_.constraints.size(); ++c) {
    auto ctx = context("constraints[" + std::to_string(c) + "] (" + scene_.constraints[c]->type + ")");
    constraints_.push_back(scene_.constraints[c]->build(ctx));
  }
  for (std::size_t i = 0; i < model_.n; ++i)
    if (model_.fixed_mask[i] != 7) free_.push_back(std::uint32_t(i));
  for (std::size_t g = 0; g < scene_.growth.size(); ++g) {
    auto ctx = context("growth[" + std::to_string(g) + "] (" + scene_.growth[g]->type + ")");
    scene_.growth[g]->build(ctx);
  }
  for (std::size_t l = 0; l < scene_.loads.size(); ++l) {
    auto ctx = context("loads[" + std::to_string(l) + "] (" + scene_.loads[l]->type + ")");
    loads_.push_back(scene_.loads[l]->build(ctx));
    if (const auto* t = dynamic_cast<const TargetSurfaceLoad*>(loads_.back().get())) targets_.push_back(t);
  }
  // The initial conditions, on the state at rest (their velocities only: the set-up above uses its
  // positions as scratch and leaves them in the reference configuration).
  for (std::size_t k = 0; k < scene_.initial.size(); ++k) {
    const auto ctx = context("initial[" + std::to_string(k) + "] (" + scene_.initial[k]->type + ")");
    scene_.initial[k]->apply(ctx, state_);
  }
}

void Simulation::add_external(const State& s, double t, Forces& f) const {
  for (const auto& l : loads_) l->add_forces(model_, s, t, load_scale_, f);
}

double Simulation::external_power(const State& s, double t) const {
  double p = 0;
  for (const auto& l : loads_) p += l->power(model_, s, t, load_scale_);
  return p;
}

void Simulation::internal_forces(const State& s, Forces& f) {
  form_->forces(s, f);
  if (model_.growth.on() && &s == &state_) {
    // The growth's power at the simulation's own state: f'(t) dU/df (a stage state of rk4 is not one).
    const double p = model_.growth.profile.rate(s.t, 1e-6 * std::max(1.0, scene_.end_time_s)) * form_->growth_dudf();
    if (growth_t_ >= 0 && s.t > growth_t_) growth_work_ += 0.5 * (growth_p_ + p) * (s.t - growth_t_);
    growth_t_ = s.t;
    growth_p_ = p;
  }
  for (const auto& c : constraints_) c->transfer_forces(f);
}

void Simulation::total_forces(const State& s, double t, Forces& f, bool with_viscosity) {
  internal_forces(s, f);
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
  apply_constraints(s, f_);
}

void Simulation::drift_rotations(State& s, double dt) const {
  if (!s.has_rotation()) return;
  for_each_particle(model_.n, [&](std::size_t i) { rotate_quaternion(s.qw[i], s.qx[i], s.qy[i], s.qz[i], s.wx[i], s.wy[i], s.wz[i], dt); });
}

void Simulation::apply_constraints(State& s, const Forces& last) {
  // In the scene's order; each books the work of the last forces over its correction and the
  // kinetic energy it removes, so that the energy balance still closes.
  for (const auto& c : constraints_) {
    double work = 0, lost = 0;
    c->apply(model_, s, t_next_, last, work, lost);
    constraint_work_ -= work;
    dissipated_ += lost;
  }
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
  const bool advances = integrator_->advances_time();
  // The power at the start of this step is the one at the end of the last (same state and time).
  const double p_before = power_valid_ && last_power_t_ == state_.t ? last_power_ : external_power(state_, state_.t);
  t_next_ = advances ? state_.t + dt_.dt_s : scene_.end_time_s;
  integrator_->step(*this);
  if (integrator_->done()) return;
  const double tnew = advances ? state_.t + dt_.dt_s : scene_.end_time_s;
  last_power_ = external_power(state_, tnew);
  last_power_t_ = tnew;
  power_valid_ = true;
  work_ += 0.5 * dt_.dt_s * (p_before + last_power_);
  if (advances) state_.t += dt_.dt_s;
  ++state_.step;
  // The watch every 10 steps, pairs included (one pass over the pairs, about 1 % of 10 steps), so
  // that a fold is reported at the step it happens, not at the next frame.
  if (state_.step % 10 == 0) check_state(true);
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
  e.growth_work = growth_work_;
  e.dissipated = dissipated_;
  return e;
}

}  // namespace lungmps::solver
