// body_force: a uniform body acceleration a on every particle of the region, F_i = m_i a (gravity:
// a bar hanging under its own weight stretches by delta = rho g L^2 / 2E).
#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"

namespace lungmps::solver {
namespace {

struct BodyForce final : LoadSpec {
  double accel[3] = {0, 0, 0};
  std::unique_ptr<Load> build(BuildContext& ctx) const override {
    auto load = std::make_unique<NodalLoad>(type, profile);
    load->set_acceleration(accel);
    const auto take = region_mask(ctx, region);
    for (std::size_t i = 0; i < ctx.model.n; ++i)
      if (take[i]) load->add_mass(i, ctx.model.mass[i]);
    load->check_not_empty(ctx.where);
    return load;
  }
};

std::unique_ptr<LoadSpec> read(ConfigReader& l, const SceneReadContext&) {
  auto s = std::make_unique<BodyForce>();
  const auto g = required_vector3(l, "acceleration_m_s2", "body acceleration (m/s^2, patient frame)");
  for (int a = 0; a < 3; ++a) s->accel[a] = g[std::size_t(a)];
  return s;
}

}  // namespace

LoadEntry body_force_entry() { return {"body_force", "`acceleration_m_s2` on every particle of the region, F_i = m_i a", read}; }

}  // namespace lungmps::solver
