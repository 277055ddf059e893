#pragma once
// The time step of a simulation (solver.md 5): dt = safety x min(elastic limit, explicit viscous limit),
// the elastic limit elastic_factor / omega_max with omega_max = max(lattice estimate, 1.1 x the
// measured highest frequency of this particle set). The measurement includes the loads' own spring
// stiffness (a target_surface pull, k |A_i| on particle i), a diagonal term k_i / m_i per particle
// in M^-1 K; a scene's dt_s above the limit is refused.
#include <array>
#include <string>
#include <vector>

#include "solver/formulation.hpp"
#include "solver/scene.hpp"
#include "solver/viscosity.hpp"

namespace lungmps::solver {

class Integrator;

struct TimeStepInfo {
  double omega_max = 0;           // rad/s, used
  double omega_loads = 0;         // sqrt(max_i k_i / m_i) of the loads' springs alone (0: dead loads only)
  double omega_lattice = 0;       // the formulation's perfect-lattice estimate
  double omega_measured = 0;      // power iteration on this particle set, the loads' springs included
  std::size_t omega_mode_at = 0;  // the particle where that mode is largest (where the step is set)
  double elastic_limit_s = 0;     // undamped limit of the integrator
  double viscous_limit_s = 0;     // explicit viscosity limit (inf when implicit or off)
  double dt_s = 0;                // used
  std::string limited_by;         // "elastic" | "viscous" | "user"
};

// Where the time step's mode is largest: its particle's reference position (mm, patient frame).
std::array<double, 3> omega_mode_at_mm(const Model& m, const TimeStepInfo& dt);

// The highest discrete frequency of M^-1 K (rad/s) by power iteration (K by a directional
// difference of the internal force, rotations included, plus diag(load_rate) on the translations when
// given: each particle's k_i / m_i of the loads' springs) from a fixed pseudo-random start, fixed
// particles held. It runs on the caller's state and force buffers (no copies: the setup's peak
// memory), which must be at rest in the reference configuration, and puts them back. mode_at, when
// given, gets the particle where the mode is largest.
double measure_omega_max(const Model& m, Formulation& form, State& rest_state, Forces& scratch, int iterations,
                         std::size_t* mode_at = nullptr, const std::vector<double>* load_rate = nullptr);

// The step and the number of steps of the run (a non-advancing integrator: its step limit);
// load_rate: per particle, the loads' spring stiffness k_i / m_i (1/s^2) at the load scale, or null.
TimeStepInfo choose_time_step(const Model& model, Formulation& form, const Viscosity* visc, const Integrator& integ,
                              const SceneConfig& scene, State& rest_state, Forces& scratch, const std::vector<double>* load_rate,
                              long& total_steps);

}  // namespace lungmps::solver
