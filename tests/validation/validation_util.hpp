#pragma once
// What the solver validation tests share: running a scene to its end, the CalculiX references' periods,
// distance fields on a grid and a box target.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <string>

#include "solver/simulation.hpp"
#include "solver/verification.hpp"
#include "solver_fixtures.hpp"
#include "test_env.hpp"

namespace lungmps::test {

using namespace lungmps::solver;
using verify::formulation;

inline void run_to_end(Simulation& sim, long max_steps = 10000000) {
  for (long k = 0; k < max_steps; ++k) {
    if (!sim.integrator().advances_time() ? sim.relax_converged() : sim.state().t >= sim.scene().end_time_s - 1e-12) break;
    sim.step();
  }
}

// The "period_s" line of a CalculiX reference in tests/validation/reference/ (0 when it has none).
inline double calculix_period(const std::string& name) {
  std::ifstream ref(test::source_dir() / "tests/validation/reference" / name);
  double T = 0;
  for (std::string line; std::getline(ref, line);)
    if (line.rfind("period_s ", 0) == 0) T = std::stod(line.substr(9));
  return T;
}

// A signed-distance field sampled on a 2 mm grid over [-60, 60] mm^3: f(x, y, z) in mm.
template <typename F>
inline Volume<float> field_mm(F f) {
  return test::sampled_field(61, 2.0, -60.0, f);
}

// A box's signed distance (mm): centre c, half extents h.
inline double box_sdf(double x, double y, double z, const double c[3], const double h[3]) {
  const double q[3] = {std::fabs(x - c[0]) - h[0], std::fabs(y - c[1]) - h[1], std::fabs(z - c[2]) - h[2]};
  const double out = std::sqrt(std::pow(std::max(q[0], 0.0), 2) + std::pow(std::max(q[1], 0.0), 2) + std::pow(std::max(q[2], 0.0), 2));
  return out + std::min(std::max({q[0], q[1], q[2]}), 0.0);
}

// The target surfaces of label 1: a box (centre c, half extents h, mm).
inline solver::TargetSurfaces box_target(std::array<double, 3> c, std::array<double, 3> h) {
  solver::TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm = {field_mm([&](double x, double y, double z) { return box_sdf(x, y, z, c.data(), h.data()); })};
  return t;
}

}  // namespace lungmps::test
