// semi_implicit: the elastic and external forces explicit, the Kelvin-Voigt viscosity implicit,
// v* = v + dt M^-1 (f_el + f_ext), (M - dt C) v_new = M v* (CG to viscosity_tolerance), the spins
// relaxed to the new velocities' rotation rate (Viscosity::relax_spins), x += dt v_new:
// the elastic limit dt <= 2 / omega_max only, whatever the viscosity.
#include "solver/integrators/integrator.hpp"
#include "solver/integrators/integrators.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {
namespace {

class SemiImplicit final : public Integrator {
 public:
  explicit SemiImplicit(double tol) : tol_(tol) {}
  std::string name() const override { return "semi_implicit"; }
  double viscous_factor() const override { return 0; }
  void step(Simulation& sim) override {
    State& s = sim.state();
    const double dt = sim.dt_info().dt_s;
    sim.total_forces(s, s.t, sim.forces(), false);
    sim.kick(s, sim.forces(), dt);
    if (Viscosity* v = sim.viscosity()) {
      v->implicit_update(s, dt, tol_);
      sim.book_dissipation(v->last_dissipation());
    }
    sim.relax_spins(s, dt);
    sim.drift(s, dt);
  }

 private:
  double tol_;
};

void read(ConfigReader& g, SceneConfig& sc) {
  sc.viscosity_tolerance =
      g.number("viscosity_tolerance", 1e-3, Range::open(0, 0.1), "relative residual of the implicit viscosity solve (CG) at convergence");
}

}  // namespace

IntegratorEntry semi_implicit_entry() {
  return {"semi_implicit",
          "elastic explicit, viscosity implicit (CG on the constant matrix to `viscosity_tolerance`): the step the elasticity allows; the "
          "default",
          read,
          [](const SceneConfig& sc) -> std::unique_ptr<Integrator> { return std::make_unique<SemiImplicit>(sc.viscosity_tolerance); }};
}

}  // namespace lungmps::solver
