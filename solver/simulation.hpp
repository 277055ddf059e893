#pragma once
// A simulation: the model built from a particle set and a scene, its formulation, the parts the
// scene names (and only those: loads, constraints and the integrator, each built from its registry
// entry), the time step, the energy balance and the stability watch. It keeps the named phases of a
// step (forces, kick, drift, constraints) that the integrators compose, and never touches a file
// format: frames and samples go to callbacks; checkpoints are plain byte buffers the caller stores.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "particles/particle_set.hpp"
#include "solver/formulation.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/loads/target_surface.hpp"
#include "solver/parts.hpp"
#include "solver/scene.hpp"
#include "solver/threads.hpp"
#include "solver/timestep.hpp"
#include "solver/viscosity.hpp"

namespace lungmps::solver {

struct Energies {
  double kinetic = 0, strain = 0, external_work = 0, dissipated = 0;
  double constraint_work = 0;  // work of the rib-cage projection (position corrections)
  double growth_work = 0;      // work of the growth: the integral of dU/dt at fixed positions (Model::growth)
};

class Archive;

class Simulation {
 public:
  // displacement_mm: the field of prescribed_displacement constraints and of target_surface loads
  // with morph "displacement" (mm, patient frame).
  Simulation(const ParticleSet& ps, const SceneConfig& scene, const TargetSurfaces* targets = nullptr,
             const VectorVolume* displacement_mm = nullptr);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;
  std::size_t prescribed_particles() const;

  const Model& model() const { return model_; }
  const State& state() const { return state_; }
  State& state() { return state_; }  // set the initial state through this, before the first step
  const SceneConfig& scene() const { return scene_; }
  const TimeStepInfo& dt_info() const { return dt_; }
  Formulation& formulation() { return *form_; }
  const Formulation& formulation() const { return *form_; }
  const Integrator& integrator() const { return *integrator_; }
  const std::vector<std::unique_ptr<Load>>& loads() const { return loads_; }
  const std::vector<std::unique_ptr<Constraint>>& constraints() const { return constraints_; }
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
  // A spring-like load's stiffness (target_surface) enters the time step: before the first step a
  // new scale sets the step again (total_steps() may change).
  void set_load_scale(double s);
  // relax: the residual force relative to the load (converged when below the tolerance).
  double residual() const { return integrator_->residual(); }
  bool relax_converged() const { return integrator_->done(); }

  // target_surface loads at the current state (see TargetResidual).
  using TargetResidual = solver::TargetResidual;
  TargetResidual target_residual() const { return solver::target_residual(targets_, state_); }

  // Checkpoint: the exact state, energy accumulators and the integrator's own state (bit-identical
  // resume; checkpoint.hpp).
  std::vector<char> save() const;
  void load(const std::vector<char>& buf);
  void visit(Archive& a);

  // --- The phases of a step, which the integrators compose (integrators/*.cpp) ---
  // Internal + external forces (+ explicit viscosity when `with_viscosity`) at state s, time t.
  // The formulation's forces, the constraints' transfers applied (mirror_clamp's ghosts).
  void internal_forces(const State& s, Forces& f);
  void total_forces(const State& s, double t, Forces& f, bool with_viscosity);
  double last_viscous_power() const { return last_visc_power_; }
  // f += every load's forces at state s, time t (scaled by the calibration's load scale).
  void add_external(const State& s, double t, Forces& f) const;
  double external_power(const State& s, double t) const;
  // v += dt f / m on the free components.
  void kick(State& s, const Forces& f, double dt) const;
  // x += dt v, the rotations, then the constraints (their work booked with forces()).
  void drift(State& s, double dt);
  void drift_rotations(State& s, double dt) const;
  // Every constraint on the new state (time_of_new_state()), its work booked with `last`.
  void apply_constraints(State& s, const Forces& last);
  Forces& forces() { return f_; }         // the step's force buffer (kept in the checkpoint)
  Forces& stage_forces() { return f2_; }  // a second buffer (rk4's stages, relax's external part); sized by its user
  Viscosity* viscosity() { return visc_.get(); }
  void book_dissipation(double e) { dissipated_ += e; }
  // The spins' viscosity where the scene asks for it (mps_song's spin_viscosity): Viscosity::relax_spins,
  // its loss booked as dissipated.
  void relax_spins(State& s, double dt) {
    if (visc_ && scene_.spin_viscosity) dissipated_ += visc_->relax_spins(s, dt);
  }
  double time_of_new_state() const { return t_next_; }
  const std::vector<std::uint32_t>& free_particles() const { return free_; }  // a free component or more

 private:
  void build_parts(const ParticleSet& ps, const TargetSurfaces* targets, const VectorVolume* displacement_mm);
  void choose_step();                        // the time step at the current load scale (at rest, before the first step)
  std::vector<double> spring_rates() const;  // the loads' k_i / m_i at scale 1 (empty: no spring-like load)
  void step_body();

  SceneConfig scene_;
  Model model_;
  std::unique_ptr<Formulation> form_;
  std::unique_ptr<Integrator> integrator_;
  std::unique_ptr<Viscosity> visc_;
  std::vector<std::unique_ptr<Load>> loads_;
  std::vector<const TargetSurfaceLoad*> targets_;  // the target_surface loads among loads_
  std::vector<std::unique_ptr<Constraint>> constraints_;
  double t_next_ = 0;  // the time of the state a step is making (prescribed positions)
  State state_;
  Forces f_, f2_;
  TimeStepInfo dt_;
  double work_ = 0, dissipated_ = 0, last_visc_power_ = 0, constraint_work_ = 0;
  // The growth's work, booked by the trapezoid between the forces of consecutive steps' own states
  // (its power f'(t) dU/df at the last of them, at growth_t_).
  double growth_work_ = 0, growth_t_ = -1, growth_p_ = 0;
  double last_power_ = 0, last_power_t_ = -1;  // external power at the end of the last step, and its time
  bool power_valid_ = false;                   // ... for the current state (false after load() or a new scale)
  double load_scale_ = 1;
  long total_steps_ = 0;
  std::vector<std::uint32_t> free_;  // particles with at least one free component
  PairExtremes extremes_;
  ThreadTuner tuner_;
};

}  // namespace lungmps::solver
