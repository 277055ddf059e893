// relax: dynamic relaxation to the static equilibrium under the loads at their final value
// (Papadrakakis 1981; solver.md 6.2): damped symplectic steps v <- ((1 - c dt/2) v + dt a) / (1 + c dt/2),
// c = 2 omega_min with omega_min^2 from the Rayleigh quotient of the last increment,
// -dx.df / dx.M dx, until the residual force falls below `tolerance` x the load (or max_steps).
// It does not advance time: every step is at the end time.
#include <cmath>

#include "solver/checkpoint.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/integrators/integrators.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {
namespace {

class Relax final : public Integrator {
 public:
  Relax(double tol, long max_steps) : tol_(tol), max_steps_(max_steps) {}
  std::string name() const override { return "relax"; }
  double viscous_factor() const override { return 0; }
  bool advances_time() const override { return false; }
  long step_limit() const override { return max_steps_; }
  bool done() const override { return done_; }
  double residual() const override { return residual_; }
  void step(Simulation& sim) override;
  void visit(Archive& a) override {
    a.value(residual_);
    a.value(done_);
    a.value(c_);
    a.array(prev_x_);
    a.array(prev_f_);
  }

 private:
  double tol_;
  long max_steps_;
  double residual_ = 1, c_ = 0;
  bool done_ = false;
  std::vector<double> prev_x_, prev_f_;
};

void Relax::step(Simulation& sim) {
  // Dynamic relaxation with adaptive viscous damping (Papadrakakis 1981; solver.md 6.2): the loads at
  // their final value, damped symplectic steps v <- ((1 - c dt/2) v + dt a) / (1 + c dt/2), and
  // c = 2 omega_min with omega_min^2 from the Rayleigh quotient of the last increment,
  // -dx.df / dx.M dx. (Kinetic damping, zeroing velocities at kinetic-energy peaks, pumps energy
  // into the highest modes of symplectic Euler at omega dt ~ 1 and was dropped.)
  State& s = sim.state();
  const Model& m = sim.model();
  const double dt = sim.dt_info().dt_s;
  Forces& f = sim.forces();
  Forces& ext = sim.stage_forces();
  const double tend = sim.scene().end_time_s;
  // The external force alone (dead loads and target pulls alike) is the reference of the
  // residual; added to the internal force it is the total.
  if (ext.fx.size() != m.n) ext.resize(m.n, false);
  std::fill(ext.fx.begin(), ext.fx.end(), 0.0);
  std::fill(ext.fy.begin(), ext.fy.end(), 0.0);
  std::fill(ext.fz.begin(), ext.fz.end(), 0.0);
  sim.add_external(s, tend, ext);
  sim.internal_forces(s, f);
  double res = 0, load = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    load += ext.fx[i] * ext.fx[i] + ext.fy[i] * ext.fy[i] + ext.fz[i] * ext.fz[i];
    f.fx[i] += ext.fx[i];
    f.fy[i] += ext.fy[i];
    f.fz[i] += ext.fz[i];
  }
  for (auto i : sim.free_particles()) {
    const std::uint8_t fm = m.fixed_mask[i];
    if (!(fm & 1)) res += f.fx[i] * f.fx[i];
    if (!(fm & 2)) res += f.fy[i] * f.fy[i];
    if (!(fm & 4)) res += f.fz[i] * f.fz[i];
  }
  residual_ = load > 0 ? std::sqrt(res / load) : std::sqrt(res);
  if (residual_ < tol_ && s.step > 0) {
    done_ = true;
    return;
  }
  if (prev_x_.empty()) {
    c_ = 0.1 * sim.dt_info().omega_max;
  } else {
    double num = 0, den = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      const double dx = s.x[i] - prev_x_[3 * i], dy = s.y[i] - prev_x_[3 * i + 1], dz = s.z[i] - prev_x_[3 * i + 2];
      num -= dx * (f.fx[i] - prev_f_[3 * i]) + dy * (f.fy[i] - prev_f_[3 * i + 1]) + dz * (f.fz[i] - prev_f_[3 * i + 2]);
      den += m.mass[i] * (dx * dx + dy * dy + dz * dz);
    }
    if (den > 0 && num > 0) c_ = std::min(2 * std::sqrt(num / den), 2 * sim.dt_info().omega_max);
  }
  prev_x_.resize(3 * m.n);
  prev_f_.resize(3 * m.n);
  for (std::size_t i = 0; i < m.n; ++i) {
    prev_x_[3 * i] = s.x[i];
    prev_x_[3 * i + 1] = s.y[i];
    prev_x_[3 * i + 2] = s.z[i];
    prev_f_[3 * i] = f.fx[i];
    prev_f_[3 * i + 1] = f.fy[i];
    prev_f_[3 * i + 2] = f.fz[i];
  }
  const double a = (1 - 0.5 * c_ * dt) / (1 + 0.5 * c_ * dt), b = dt / (1 + 0.5 * c_ * dt);
  const bool rot = s.has_rotation();
  for_each_particle(m.n, [&](std::size_t i) {
    const std::uint8_t fm = m.fixed_mask[i];
    s.vx[i] = (fm & 1) ? 0 : a * s.vx[i] + b * f.fx[i] / m.mass[i];
    s.vy[i] = (fm & 2) ? 0 : a * s.vy[i] + b * f.fy[i] / m.mass[i];
    s.vz[i] = (fm & 4) ? 0 : a * s.vz[i] + b * f.fz[i] / m.mass[i];
    if (rot && fm != 7) {
      s.wx[i] = a * s.wx[i] + b * f.tx[i] / m.inertia_of(i);
      s.wy[i] = a * s.wy[i] + b * f.ty[i] / m.inertia_of(i);
      s.wz[i] = a * s.wz[i] + b * f.tz[i] / m.inertia_of(i);
    }
    s.x[i] += dt * s.vx[i];
    s.y[i] += dt * s.vy[i];
    s.z[i] += dt * s.vz[i];
  });
  sim.drift_rotations(s, dt);
  sim.apply_constraints(s, f);
}

void read(ConfigReader& g, SceneConfig& sc) {
  sc.relax_tolerance = g.number("tolerance", 1e-6, Range::open(0, 1), "residual force / load force at convergence");
  sc.relax_max_steps = g.integer("max_steps", 200000, 1, 100000000, "step limit");
}

}  // namespace

IntegratorEntry relax_entry() {
  return {
      "relax", "dynamic relaxation with adaptive viscous damping to the end state (`tolerance`, `max_steps`); does not advance time", read,
      [](const SceneConfig& sc) -> std::unique_ptr<Integrator> { return std::make_unique<Relax>(sc.relax_tolerance, sc.relax_max_steps); }};
}

}  // namespace lungmps::solver
