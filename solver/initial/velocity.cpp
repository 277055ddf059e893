// velocity: a uniform initial velocity v (velocity_m_s) on the region's particles.
#include "solver/initial/initial.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

struct Velocity final : InitialSpec {
  double v[3] = {0, 0, 0};
  void apply(const BuildContext& ctx, State& s) const override {
    for (std::size_t i = 0; i < ctx.model.n; ++i)
      if (ctx.region.contains(region, i)) set_velocity(ctx.model, s, i, v[0], v[1], v[2]);
  }
};

std::unique_ptr<InitialSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<Velocity>();
  const auto v = required_vector3(c, "velocity_m_s", "initial velocity (m/s, patient frame)");
  for (int a = 0; a < 3; ++a) s->v[a] = v[std::size_t(a)];
  return s;
}

}  // namespace

InitialEntry velocity_entry() { return {"velocity", "a uniform initial `velocity_m_s` on the region", read}; }

}  // namespace lungmps::solver
