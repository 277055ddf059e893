// bottom_pressure: the diaphragm's push, a pressure p on the lower surface, F_i = p A_i on the
// surface particles whose area vector points inferior (towards -superior_z z) within max_angle_deg,
// and on the near-surface particles around them (their neighbours within the support).
#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

struct BottomPressure final : LoadSpec {
  double pressure_pa = 0, max_angle_deg = 60;
  std::unique_ptr<Load> build(BuildContext& ctx) const override {
    const std::size_t n = ctx.model.n;
    const auto& ps = ctx.ps;
    const auto& A = ctx.basis.area();
    const double cosmax = std::cos(max_angle_deg * 3.14159265358979323846 / 180);
    std::vector<std::uint8_t> seed(n, 0);
    for (std::size_t i = 0; i < n; ++i) {
      const double a = A.norm(i);
      if (ps.surface[i] && a > 1e-6 * A.max && -ps.superior_z * A.z[i] / a >= cosmax && ctx.region.contains(region, i)) seed[i] = 1;
    }
    std::vector<std::uint8_t> take = seed;
    for_each_pair(ctx.model.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
      if (seed[i] && ctx.region.contains(region, j)) take[j] = 1;
      if (seed[j] && ctx.region.contains(region, i)) take[i] = 1;
    });
    auto load = std::make_unique<NodalLoad>(type, profile);
    for_each_loaded(ctx, take, true,
                    [&](std::size_t i) { load->add(i, pressure_pa * A.x[i], pressure_pa * A.y[i], pressure_pa * A.z[i]); });
    load->check_not_empty(ctx.where);
    return load;
  }
};

std::unique_ptr<LoadSpec> read(ConfigReader& l, const SceneReadContext&) {
  auto s = std::make_unique<BottomPressure>();
  s->pressure_pa = l.required_number("pressure_pa", Range::any(), "outward pressure on the lower surface (Pa)");
  s->max_angle_deg = l.number("max_angle_deg", 60, Range::open(0, 90), "surfaces whose outward normal is within this angle of inferior");
  return s;
}

}  // namespace

LoadEntry bottom_pressure_entry() {
  return {"bottom_pressure", "`pressure_pa` on the lower surface within `max_angle_deg` of inferior (the diaphragm's push)", read};
}

}  // namespace lungmps::solver
