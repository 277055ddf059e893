// symplectic_euler: v += dt a(x, v), x += dt v (the viscosity explicit, in a).
// velocity_verlet: v += dt/2 a(x), x += dt v, v += dt/2 a(x_new); the forces at the end of a step
// are those at the start of the next, kept between steps (and in the checkpoint).
// Both: the elastic limit dt <= 2 / omega_max, the explicit viscosity's dt <= 2 / rate; the spins'
// viscosity (Viscosity::relax_spins) relaxed implicitly before the drift.
#include "solver/checkpoint.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/integrators/integrators.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {
namespace {

class Symplectic final : public Integrator {
 public:
  explicit Symplectic(bool verlet) : verlet_(verlet) {}
  std::string name() const override { return verlet_ ? "velocity_verlet" : "symplectic_euler"; }
  void step(Simulation& sim) override {
    State& s = sim.state();
    Forces& f = sim.forces();
    const double dt = sim.dt_info().dt_s;
    if (!verlet_) {
      sim.total_forces(s, s.t, f, true);
      sim.kick(s, f, dt);
    } else {
      if (!valid_) sim.total_forces(s, s.t, f, true);
      sim.kick(s, f, 0.5 * dt);
    }
    sim.relax_spins(s, dt);  // backward Euler: any dt
    sim.drift(s, dt);
    if (verlet_) {
      sim.total_forces(s, s.t + dt, f, true);
      sim.kick(s, f, 0.5 * dt);
      valid_ = true;
    }
    if (sim.viscosity_on()) sim.book_dissipation(-sim.last_viscous_power() * dt);
  }
  void forces_changed() override { valid_ = false; }
  void visit(Archive& a) override { a.value(valid_); }

 private:
  bool verlet_;
  bool valid_ = false;  // velocity Verlet: the force buffer holds the forces of the current state
};

void no_keys(ConfigReader&, SceneConfig&) {}

}  // namespace

IntegratorEntry symplectic_euler_entry() {
  return {"symplectic_euler", "explicit, symplectic (positions second order, as leapfrog); the viscosity explicit", no_keys,
          [](const SceneConfig&) -> std::unique_ptr<Integrator> { return std::make_unique<Symplectic>(false); }};
}
IntegratorEntry velocity_verlet_entry() {
  return {"velocity_verlet", "explicit, second order, symplectic (the forces kept from step to step); the viscosity explicit", no_keys,
          [](const SceneConfig&) -> std::unique_ptr<Integrator> { return std::make_unique<Symplectic>(true); }};
}

}  // namespace lungmps::solver
