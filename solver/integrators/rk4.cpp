// rk4: classical fourth-order Runge-Kutta on (x, v, q, w), quaternions renormalised at every stage
// (solver.md 1.3 item 8); the viscosity explicit. Its limits: dt <= 2 sqrt(2) / omega_max (elastic) and
// dt <= 2.785 / rate (viscous, the real-axis reach of RK4's stability region).
#include <cmath>

#include "solver/integrators/integrator.hpp"
#include "solver/integrators/integrators.hpp"
#include "solver/simulation.hpp"

namespace lungmps::solver {
namespace {

class Rk4 final : public Integrator {
 public:
  std::string name() const override { return "rk4"; }
  double elastic_factor() const override { return 2 * std::sqrt(2.0); }
  double viscous_factor() const override { return 2.785; }
  void step(Simulation& sim) override;
};

void Rk4::step(Simulation& sim) {
  // Classical RK4 on (x, v, q, w); quaternions renormalised at every stage (solver.md 1.3 item 8).
  const double dt = sim.dt_info().dt_s;
  const State y0 = sim.state();
  const Model& m = sim.model();
  const bool rot = y0.has_rotation();
  const std::size_t n = m.n;
  struct Deriv {
    std::vector<double> dx, dy, dz, dvx, dvy, dvz, dqw, dqx, dqy, dqz, dwx, dwy, dwz;
  };
  Forces& f2 = sim.stage_forces();
  if (f2.fx.size() != n) f2.resize(n, rot);
  auto derivative = [&](const State& s, double t, Deriv& d) {
    sim.total_forces(s, t, f2, true);
    d.dx = s.vx;
    d.dy = s.vy;
    d.dz = s.vz;
    d.dvx.resize(n);
    d.dvy.resize(n);
    d.dvz.resize(n);
    for_each_particle(n, [&](std::size_t i) {
      const std::uint8_t fm = m.fixed_mask[i];
      d.dvx[i] = (fm & 1) ? 0 : f2.fx[i] / m.mass[i];
      d.dvy[i] = (fm & 2) ? 0 : f2.fy[i] / m.mass[i];
      d.dvz[i] = (fm & 4) ? 0 : f2.fz[i] / m.mass[i];
    });
    if (rot) {
      d.dqw.resize(n);
      d.dqx.resize(n);
      d.dqy.resize(n);
      d.dqz.resize(n);
      d.dwx.resize(n);
      d.dwy.resize(n);
      d.dwz.resize(n);
      for_each_particle(n, [&](std::size_t i) {
        // dq/dt = 1/2 (0, w) (x) q
        const double wx = s.wx[i], wy = s.wy[i], wz = s.wz[i];
        d.dqw[i] = 0.5 * (-wx * s.qx[i] - wy * s.qy[i] - wz * s.qz[i]);
        d.dqx[i] = 0.5 * (wx * s.qw[i] + wy * s.qz[i] - wz * s.qy[i]);
        d.dqy[i] = 0.5 * (-wx * s.qz[i] + wy * s.qw[i] + wz * s.qx[i]);
        d.dqz[i] = 0.5 * (wx * s.qy[i] - wy * s.qx[i] + wz * s.qw[i]);
        const bool fixed = m.fixed_mask[i] == 7;
        d.dwx[i] = fixed ? 0 : f2.tx[i] / m.inertia_of(i);
        d.dwy[i] = fixed ? 0 : f2.ty[i] / m.inertia_of(i);
        d.dwz[i] = fixed ? 0 : f2.tz[i] / m.inertia_of(i);
      });
    }
    return sim.last_viscous_power();
  };
  auto advance = [&](const State& base, const Deriv& d, double h, State& out) {
    out = base;
    for_each_particle(n, [&](std::size_t i) {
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
    });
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
  State& s = sim.state();
  auto comb = [&](std::vector<double>& v, const std::vector<double>& a, const std::vector<double>& b, const std::vector<double>& c,
                  const std::vector<double>& d) {
    for_each_particle(n, [&](std::size_t i) { v[i] += dt / 6 * (a[i] + 2 * b[i] + 2 * c[i] + d[i]); });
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
    for_each_particle(n, [&](std::size_t i) {
      const double inv = 1 / std::sqrt(s.qw[i] * s.qw[i] + s.qx[i] * s.qx[i] + s.qy[i] * s.qy[i] + s.qz[i] * s.qz[i]);
      s.qw[i] *= inv;
      s.qx[i] *= inv;
      s.qy[i] *= inv;
      s.qz[i] *= inv;
    });
  }
  // RK4 fills its stage buffer, not the step's: the constraints book their work with the last stage's forces.
  sim.apply_constraints(s, f2);
  if (sim.viscosity_on()) sim.book_dissipation(-(dt / 6 * (p1 + 2 * p2 + 2 * p3 + p4)));
}

void no_keys(ConfigReader&, SceneConfig&) {}

}  // namespace

IntegratorEntry rk4_entry() {
  return {"rk4", "explicit, fourth order (the seeds'), not symplectic; the viscosity explicit", no_keys,
          [](const SceneConfig&) -> std::unique_ptr<Integrator> { return std::make_unique<Rk4>(); }};
}

}  // namespace lungmps::solver
