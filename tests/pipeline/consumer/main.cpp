// Runs the installed solver: a 4 x 4 x 4 block under a shipped scene's material, pulled by gravity
// (constant) for 20 steps; prints the particle count, the step count and the largest displacement (mm).
#include <cmath>
#include <cstdio>

#include "particles/particle_set.hpp"
#include "particles/units.hpp"
#include "solver/scene.hpp"
#include "solver/simulation.hpp"

int main() {
  using namespace lungmps;
  const auto ps = lattice_block(4, 4, 4, 5.0, 1);
  nlohmann::json j = {
      {"schema_version", 1},
      {"integrator", {{"type", "symplectic_euler"}}},
      {"time", {{"end_s", 1}}},
      {"materials", {{"lung", {{"labels", {1}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.3}, {"density_kg_m3", 960}}}}},
      {"loads", nlohmann::json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, 0, -9.81}}, {"profile", "constant"}}})}};
  solver::Simulation sim(ps, solver::read_scene(j, "consumer", "."), nullptr);
  for (int k = 0; k < 20; ++k) sim.step();
  double umax = 0;
  const auto& m = sim.model();
  for (std::size_t i = 0; i < m.n; ++i) umax = std::max(umax, std::fabs(sim.state().z[i] - m.Z[i]));
  const auto scene = solver::read_scene_file(std::string(LUNGMPS_SCENES) + "/surface_driven.json");
  std::printf("%zu %ld %.12e %.9f %s\n", m.n, sim.state().step, sim.state().t, units::si_to_mm(umax), scene.integrator.c_str());
  return 0;
}
