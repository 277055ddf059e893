#pragma once
// An integrator: how one step advances the simulation, composed from the simulation's named phases
// (total_forces, kick, drift, apply_constraints; simulation.hpp). Each owns its stability factor,
// whether it advances time, when it is done and its own checkpoint state; registry.cpp lists them.
#include <string>

#include "solver/scene.hpp"

namespace lungmps::solver {

class Simulation;
class Archive;

class Integrator {
 public:
  virtual ~Integrator() = default;
  virtual std::string name() const = 0;
  // The undamped elastic limit: dt <= elastic_factor / omega_max.
  virtual double elastic_factor() const { return 2.0; }
  // An explicit viscosity's limit, dt <= viscous_factor / (largest viscous rate); 0 where the
  // integrator treats the viscosity implicitly (or not at all).
  virtual double viscous_factor() const { return 2.0; }
  // false: the steps do not advance time (relax converges at the end time, up to step_limit()).
  virtual bool advances_time() const { return true; }
  virtual long step_limit() const { return 0; }
  virtual void step(Simulation& sim) = 0;
  virtual bool done() const { return false; }
  // relax: the residual force relative to the load.
  virtual double residual() const { return 1; }
  // The forces kept from the last step no longer hold (a new load scale, a loaded checkpoint).
  virtual void forces_changed() {}
  // Its own state, both directions (checkpoint.hpp).
  virtual void visit(Archive& a) { (void)a; }
};

}  // namespace lungmps::solver
