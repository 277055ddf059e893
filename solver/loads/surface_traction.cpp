// surface_traction: a uniform traction t = T d on the surface (d a unit direction). "consistent":
// the nodal forces of the uniform uniaxial stress sigma = T d d^T (exact for tl_corrected);
// "area": F_i = T a_i d on the surface particles, a_i = V_i^(2/3) their face area (for mps_song,
// whose surface is not first-order consistent).
#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"

namespace lungmps::solver {
namespace {

struct SurfaceTraction final : LoadSpec {
  double traction_pa = 0;
  std::array<double, 3> direction{0, 0, 0};
  bool area = false;
  std::unique_ptr<Load> build(BuildContext& ctx) const override {
    const Model& m = ctx.model;
    auto load = std::make_unique<NodalLoad>(type, profile);
    std::vector<double> tx, ty, tz;
    if (!area) {
      double sig[9];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) sig[3 * r + c] = direction[std::size_t(r)] * direction[std::size_t(c)];
      ctx.basis.uniform_stress(sig, tx, ty, tz);
    }
    for_each_loaded(ctx, region_mask(ctx, region), !area, [&](std::size_t i) {
      if (!area) {
        load->add(i, traction_pa * tx[i], traction_pa * ty[i], traction_pa * tz[i]);
        return;
      }
      if (!ctx.ps.surface[i]) return;
      const double a = std::cbrt(m.volume[i]) * std::cbrt(m.volume[i]);
      load->add(i, traction_pa * a * direction[0], traction_pa * a * direction[1], traction_pa * a * direction[2]);
    });
    load->check_not_empty(ctx.where);
    return load;
  }
};

std::unique_ptr<LoadSpec> read(ConfigReader& l, const SceneReadContext& ctx) {
  auto s = std::make_unique<SurfaceTraction>();
  s->traction_pa = l.required_number("traction_pa", Range::any(), "traction magnitude (Pa)");
  const auto d = required_vector3(l, "direction", "traction direction (patient frame)");
  const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (!(n > 0)) l.fail("direction", "must not be zero");
  s->direction = {d[0] / n, d[1] / n, d[2] / n};
  s->area = l.choice("distribution", ctx.scene.formulation == "mps_song" ? "area" : "consistent", {"consistent", "area"},
                     "consistent: the nodal forces of the uniform uniaxial stress (exact for tl_corrected); area: the "
                     "traction times each surface particle's face area (for mps_song, whose surface is not first-order "
                     "consistent)") == "area";
  return s;
}

}  // namespace

LoadEntry surface_traction_entry() {
  return {"surface_traction", "`traction_pa` along `direction` on the surface, `distribution` consistent (exact for tl_corrected) or area",
          read};
}

}  // namespace lungmps::solver
