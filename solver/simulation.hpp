#pragma once
// A simulation: the model built from a particle set and a scene, its formulation, the terms the
// scene names (and only those), loads, constraints, the integrator, the time-step limits, the
// energy balance and the stability watch. It never touches a file format: frames and samples go
// to callbacks; checkpoints are plain byte buffers the caller stores.
#include <functional>
#include <memory>
#include <string>
#include <deque>
#include <vector>

#include "particles/particle_set.hpp"
#include "solver/formulation.hpp"
#include "solver/scene.hpp"
#include "solver/threads.hpp"
#include "solver/viscosity.hpp"

namespace lungmps::solver {

// A load as dead nodal forces (reference directions) scaled by its time profile. A body force
// keeps only its acceleration (f_i = m_i a): no per-particle forces for a load on every particle.
struct NodalLoad {
  std::string type;
  Profile profile;
  std::vector<std::uint32_t> idx;
  std::vector<double> fx, fy, fz;  // full-scale forces (N); empty for a body force
  bool per_mass = false;           // body force: f_i = m_i accel
  double accel[3] = {0, 0, 0};     // m/s^2 at full scale
  double total_n = 0;              // sum of |f| at full scale
  // Full-scale force on the q-th particle (i = idx[q]).
  void force(const std::vector<double>& mass, std::size_t q, double f[3]) const {
    if (per_mass) {
      const double m = mass[idx[q]];
      for (int a = 0; a < 3; ++a) f[a] = m * accel[a];
    } else {
      f[0] = fx[q];
      f[1] = fy[q];
      f[2] = fz[q];
    }
  }
};

// target_surface: surface particles pulled along the gradient of their label's signed distance
// to the target surface, f_i = -k (d(x_i) - d*_i) |A_i| grad d / |grad d| (tangential sliding is
// free), where d*_i is the value the particle should read: it keeps its depth below the surface.
// With start fields (TargetSurfaces::start_sdf_mm) the field is d = (1 - s) d_start + s d_end, s the
// profile, and d*_i = d_start(X_i), at a constant k; without, d = d_end, d*_i = -depth_i and k is
// ramped by the profile; the distance d - d* saturates at max_pull (if set),
// only where grad d agrees with the particle's own outward normal (within 60 degrees): a particle
// whose closest target point lies sideways (across the heart border, say) is left to elasticity
// instead of being dragged to the wrong part of the surface.
// A signed distance field packed for the pull: per voxel its value (mm) and its gradient (per mm,
// patient frame; central differences), so that one trilinear pass over the eight corners gives both,
// and the gradient is continuous across cell faces. Kept on the index box [lo, hi) of the source
// grid only (the region the pulled particles can reach), 16 bytes per voxel.
struct GradientField {
  ImageGrid grid;
  std::vector<float> v;  // 4 per voxel
  GradientField(const Volume<float>& f, const std::array<long, 3>& lo, const std::array<long, 3>& hi);
  double at(const Vec3d& p_mm, double* grad) const;
};

struct TargetLoad {
  Profile profile;
  double k_pa_per_m = 0;
  std::vector<std::uint32_t> idx;
  std::vector<double> area;                 // |A_i| (m^2)
  std::vector<double> depth;                // the particle's depth below its start surface (m)
  std::vector<const GradientField*> sdf;    // per particle: its label's field
  std::vector<const GradientField*> sdf0;   // per particle: its label's start field (morph only)
  std::vector<double> phi0;                 // d_start(X_i) (m, morph only)
  std::size_t n_via = 0;                    // targets passed on the way (TargetSurfaces::via_sdf_mm)
  std::vector<const GradientField*> via;    // per particle and via target: via[q * n_via + m]
  bool morph = false;
  // morph "displacement": the start surface is carried by s u (mm, start grid: x + u(x) is where
  // start point x goes), d = (1 - s^4) d_start(psi_s(x)) + s^4 d_end(x), psi_s the inverse of
  // X -> X + s u(X) (fixed-point iterations); the gradient is taken as (1 - s^4) grad d_start(psi_s)
  // + s^4 grad d_end (the field's own gradient left out). Null: the blend.
  const VectorVolume* path = nullptr;
  double max_pull_m = 0;                    // saturation distance (0: none)
  std::vector<double> nx, ny, nz;           // reference outward normal of the particle
  std::size_t interface = 0;                // pulled particles inside the body, on their label's boundary
  // support_exponent p > 0: |f_i| <= k max_pull dl^2 min(1, n_i / n_face)^p (N), n_i the particle's
  // reference number density, n_face the median over the pulled surface particles: no particle is
  // pulled harder than a flat face particle, and one with less support (a corner, a ridge the
  // staircase leaves, whose area vector is large and whose support small) less, so that it is not
  // pulled off the body.
  std::vector<double> max_force_n;
  // relief_ratio r_on > 0 (strain relief): the pull is scaled by a(q) = min(1, a_c, a_s), a_c =
  // (r_min - r_lo) / (r_on - r_lo) with r_min the smallest current / reference length over the
  // particle's pairs and r_lo the scene's min_stretch, a_s = (r_hi - r_max) / (r_hi - 1 / r_on) with
  // r_max the largest and r_hi max_stretch (each clamped to [0, 1]): a particle whose neighbourhood
  // the pull is crushing or tearing lets go before a pair reaches the limit that stops the run.
  // Each pulled particle's neighbours (both directions) in compressed rows with 1 / |r0|^2, in
  // the order of idx; `relief` their a at the last state evaluated (scratch of the const force
  // evaluation). (A reach over the neighbours' pairs too was tried: Learn2Reg 3.5 mm 7.92 mm
  // against 7.86, 2 mm stops at t = 0.32 s against 0.30; not kept.)
  double relief_on = 0, relief_lo = 0, relief_hi = 0;
  std::vector<std::uint64_t> nb_start;
  std::vector<std::uint32_t> nb_index;
  std::vector<float> nb_inv_r02;
  mutable std::vector<double> relief;
};

// prescribed_displacement: the selected particles follow x_i(t) = X_i + s(t) u(X_i), v_i = s'(t) u(X_i),
// u a displacement field given by the caller (e.g. a deformable registration of the start and end
// CTs; mm on an image grid, sampled trilinearly at the reference positions), s the profile. They
// are held for the integrators (no force moves them) and set after each drift; the work their
// motion does on the rest is booked as constraint work.
struct Prescribed {
  Profile profile;
  std::vector<std::uint32_t> idx;
  std::vector<double> ux, uy, uz;  // m, full scale
};

struct RibCage {
  std::vector<std::uint32_t> idx;
  double cap_x = 0, cap_y = 0;     // m
};

struct TimeStepInfo {
  double omega_max = 0;            // rad/s, elastic, used
  double omega_lattice = 0;        // the formulation's perfect-lattice estimate
  double omega_measured = 0;       // power iteration on this particle set
  double elastic_limit_s = 0;      // undamped limit of the integrator
  double viscous_limit_s = 0;      // explicit viscosity limit (inf when implicit or off)
  double dt_s = 0;                 // used
  std::string limited_by;          // "elastic" | "viscous" | "user"
};

struct Energies {
  double kinetic = 0, strain = 0, external_work = 0, dissipated = 0;
  double constraint_work = 0;  // work of the rib-cage projection (position corrections)
};

class Simulation {
 public:
  // displacement_mm: the field of prescribed_displacement constraints and of target_surface loads
  // with morph "displacement" (mm, patient frame).
  Simulation(const ParticleSet& ps, const SceneConfig& scene, const TargetSurfaces* targets = nullptr,
             const VectorVolume* displacement_mm = nullptr);
  std::size_t prescribed_particles() const;

  const Model& model() const { return model_; }
  const State& state() const { return state_; }
  State& state() { return state_; }  // set the initial state through this, before the first step
  const SceneConfig& scene() const { return scene_; }
  const TimeStepInfo& dt_info() const { return dt_; }
  Formulation& formulation() { return *form_; }
  const std::vector<NodalLoad>& loads() const { return loads_; }
  bool viscosity_on() const { return bool(visc_); }
  const Viscosity* viscosity() const { return visc_.get(); }
  long total_steps() const { return total_steps_; }

  // One integrator step; throws NumericalError from the stability watch. Its team size is the
  // thread tuner's (threads.hpp; the full team when the tuner is off), restored after.
  void step();
  ThreadTuner& thread_tuner() { return tuner_; }
  const ThreadTuner& thread_tuner() const { return tuner_; }
  // The stability watch over positions, velocities and pair stretch (also run by step()).
  void check_state(bool pairs);
  // The most compressed and most stretched neighbour pairs (current over reference length) at the
  // last check_state(true), with their particles: what the stability limits are judged on, for a
  // forecast before a pair reaches them.
  struct PairExtremes {
    double t = -1, min_ratio = 1, max_ratio = 1;
    std::size_t min_i = 0, min_j = 0, max_i = 0, max_j = 0;
  };
  const PairExtremes& pair_extremes() const { return extremes_; }
  Energies energies();
  // Calibration: scales every load (the forces of the current state are stale after it).
  void set_load_scale(double s) { load_scale_ = s; power_valid_ = false; f_valid_ = false; }
  // relax: the residual force relative to the load (converged when below the tolerance).
  double residual() const { return residual_; }
  bool relax_converged() const { return relax_done_; }

  // target_surface loads at the current state: how many particles they hold, how many the pull
  // acts on, and |d - d*| over those (mm), the distance still to go.
  struct TargetResidual {
    std::size_t particles = 0, acting = 0, interface = 0;  // interface: inside the body, on their label's boundary
    double mean_mm = 0, p95_mm = 0, max_mm = 0;
  };
  TargetResidual target_residual() const;

  // Internal + external forces (+ explicit viscosity when `with_viscosity`) at state s, time t.
  void total_forces(const State& s, double t, Forces& f, bool with_viscosity);
  double external_power(const State& s, double t) const;

  // Checkpoint: the exact state and energy accumulators (bit-identical resume).
  std::vector<char> save() const;
  void load(const std::vector<char>& buf);

 private:
  void build_loads(const ParticleSet& ps, const TargetSurfaces* targets, const VectorVolume* displacement_mm);
  void build_constraints(const ParticleSet& ps, const VectorVolume* displacement_mm);
  void choose_dt();
  double measure_omega_max(int iterations);  // constructor only: the state is at rest in the reference configuration
  void apply_constraints(State& s);
  void add_external(const State& s, double t, Forces& f) const;
  void drift_rotations(State& s, double dt) const;
  // x += dt v, rotations, then the constraints.
  void drift(State& s, double dt);
  void kick(State& s, const Forces& f, double dt) const;
  void step_symplectic(bool verlet);
  void step_semi_implicit();
  void step_rk4();
  void step_relax();
  void step_body();

  SceneConfig scene_;
  Model model_;
  std::unique_ptr<Formulation> form_;
  std::unique_ptr<Viscosity> visc_;
  std::vector<NodalLoad> loads_;
  std::vector<TargetLoad> targets_;
  std::deque<GradientField> packed_;        // the target fields, packed (stable addresses)
  VectorVolume path_;                       // target_surface morph "displacement": the field (a copy)
  std::vector<RibCage> cages_;
  std::vector<Prescribed> prescribed_;
  double t_next_ = 0;  // the time of the state a step is making (prescribed positions)
  State state_;
  Forces f_, f2_;
  const Forces* last_forces_ = &f_;  // the forces the constraints' work is booked with (rk4: its last stage's)
  bool f_valid_ = false;  // velocity Verlet: forces of the current state
  TimeStepInfo dt_;
  double work_ = 0, dissipated_ = 0, last_visc_power_ = 0, constraint_work_ = 0;
  double last_power_ = 0, last_power_t_ = -1;  // external power at the end of the last step, and its time
  bool power_valid_ = false;  // ... for the current state (false after load() or a new scale)
  double load_scale_ = 1;
  double residual_ = 1, relax_c_ = 0;
  std::vector<double> relax_prev_x_, relax_prev_f_;
  bool relax_done_ = false;
  long total_steps_ = 0;
  std::vector<std::uint32_t> free_;  // particles with at least one free component
  PairExtremes extremes_;
  ThreadTuner tuner_;
};

}  // namespace lungmps::solver
