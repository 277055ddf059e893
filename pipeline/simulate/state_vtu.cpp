#include "pipeline/simulate/state_vtu.hpp"

#include <vector>

#include "particles/units.hpp"
#include "particles/vtu_io.hpp"

namespace lungmps {

using solver::Simulation;

void write_state_vtu(const std::string& path, Simulation& sim, const ParticleSet& ps) {
  const auto& m = sim.model();
  const auto& s = sim.state();
  const std::size_t n = m.n;
  std::vector<double> x(n), y(n), z(n);
  VtuArray id{"id", 1, {}, {}, {}, ps.id}, label{"label", 1, {}, {}, ps.label, {}};
  VtuArray disp{"displacement_mm", 3, std::vector<double>(3 * n), {}, {}, {}};
  VtuArray vel{"velocity_m_s", 3, {}, std::vector<float>(3 * n), {}, {}};
  VtuArray pres{"pressure_pa", 1, {}, std::vector<float>(n), {}, {}};
  VtuArray vm{"von_mises_pa", 1, {}, std::vector<float>(n), {}, {}};
  std::vector<double> p, v;
  sim.formulation().stress_fields(s, p, v);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = units::si_to_mm(s.x[i]);
    y[i] = units::si_to_mm(s.y[i]);
    z[i] = units::si_to_mm(s.z[i]);
    disp.f64[3 * i] = units::si_to_mm(s.x[i] - m.X[i]);
    disp.f64[3 * i + 1] = units::si_to_mm(s.y[i] - m.Y[i]);
    disp.f64[3 * i + 2] = units::si_to_mm(s.z[i] - m.Z[i]);
    vel.f32[3 * i] = float(s.vx[i]);
    vel.f32[3 * i + 1] = float(s.vy[i]);
    vel.f32[3 * i + 2] = float(s.vz[i]);
    pres.f32[i] = float(p[i]);
    vm.f32[i] = float(v[i]);
  }
  write_points_vtu(path, x, y, z, {id, label, disp, vel, pres, vm}, {{"TimeValue", s.t}});
}

}  // namespace lungmps
