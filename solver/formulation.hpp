#pragma once
// An elastic formulation: internal forces (and torques) of a state, its stored energy, the
// per-particle stress for output, and the discrete elastic frequency limit for the time step.
#include <memory>
#include <string>
#include <vector>

#include "solver/model.hpp"
#include "solver/state.hpp"

namespace lungmps::solver {

class Formulation {
 public:
  virtual ~Formulation() = default;
  virtual std::string name() const = 0;
  virtual bool has_rotation() const { return false; }
  // Neighbour radius in lattice spacings that the formulation needs.
  virtual double support_dl() const = 0;
  // Called once the model (with neighbours) exists.
  virtual void setup(const Model& m) = 0;
  // Internal elastic forces: overwrites f (and torques when has_rotation()).
  virtual void forces(const State& s, Forces& f) = 0;
  virtual double strain_energy(const State& s) = 0;
  // Pressure (Pa, positive in compression) and von Mises stress (Pa) per particle.
  virtual void stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) = 0;
  // Highest discrete frequency of the elastic operator (rad/s) on a lattice of spacing dl (solver.md 5).
  virtual double omega_max(const Model& m) const = 0;
  // With growth (Model::growth): dU/df at fixed positions at the last forces() call, f the growth's
  // profile (the growth's power is f'(t) times it); 0 for a formulation without growth.
  virtual double growth_dudf() const { return 0; }
};

}  // namespace lungmps::solver
