// bending_mode: the first free-free bending mode of an Euler-Bernoulli beam along `axis` from
// start_mm over length_mm, as a velocity along `direction` (MphElastic's bar example):
//   v(x) = V/2 (cosh bx + cos bx - sigma (sinh bx + sin bx)),  x from the start, b = 4.730041 / L,
//   sigma = (cosh bL - cos bL) / (sinh bL - sin bL),
// so that both ends move at end_velocity_m_s V and the field carries no net momentum or angular
// momentum (orthogonal to the rigid modes).
#include <cmath>

#include "particles/units.hpp"
#include "solver/initial/initial.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

struct BendingMode final : InitialSpec {
  int axis = 0, direction = 1;
  double start_mm = 0, length_mm = 0, v_end = 0;
  void apply(const BuildContext& ctx, State& s) const override {
    const Model& m = ctx.model;
    const double L = units::mm_to_si(length_mm), x0 = units::mm_to_si(start_mm);
    const double bL = 4.730040745, b = bL / L;
    const double sigma = (std::cosh(bL) - std::cos(bL)) / (std::sinh(bL) - std::sin(bL));
    const std::vector<double>* X[3] = {&m.X, &m.Y, &m.Z};
    for (std::size_t i = 0; i < m.n; ++i) {
      if (!ctx.region.contains(region, i)) continue;
      const double x = (*X[axis])[i] - x0;
      const double v = v_end * 0.5 * (std::cosh(b * x) + std::cos(b * x) - sigma * (std::sinh(b * x) + std::sin(b * x)));
      double u[3] = {0, 0, 0};
      u[direction] = v;
      set_velocity(m, s, i, u[0], u[1], u[2]);
    }
  }
};

std::unique_ptr<InitialSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<BendingMode>();
  const std::vector<std::string> axes = {"x", "y", "z"};
  const auto a = c.choice("axis", "x", axes, "the beam's axis");
  const auto d = c.choice("direction", "y", axes, "the direction it bends in");
  s->axis = int(a[0] - 'x');
  s->direction = int(d[0] - 'x');
  if (s->axis == s->direction) c.fail("direction", "= \"" + d + "\" is the beam's axis: a bending mode moves across it");
  s->start_mm = c.number("start_mm", 0, Range::any(), "where the beam starts along its axis (mm)");
  s->length_mm = c.required_number("length_mm", Range::positive(), "the beam's length (mm)");
  s->v_end = c.required_number("end_velocity_m_s", Range::any(), "the velocity at both ends (m/s; small: linear theory)");
  return s;
}

}  // namespace

InitialEntry bending_mode_entry() {
  return {"bending_mode",
          "a free-free beam's first bending mode as a velocity (`axis`, `direction`, `start_mm`, `length_mm`, `end_velocity_m_s`)", read};
}

}  // namespace lungmps::solver
