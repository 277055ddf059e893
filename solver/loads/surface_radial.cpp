// surface_radial: a uniform outward traction p on the lung surface, the consistent pleural
// pressure F_i = p A_i (direction "normal"), or the seeds' radial loading along the unit radius
// r_i from the label's centroid, F_i = p (A_i . r_i) r_i (direction "radial").
#include <map>

#include "solver/loads/loads.hpp"
#include "solver/loads/nodal_load.hpp"

namespace lungmps::solver {
namespace {

struct SurfaceRadial final : LoadSpec {
  double traction_pa = 0;
  bool radial = false;
  std::unique_ptr<Load> build(BuildContext& ctx) const override {
    const Model& m = ctx.model;
    auto load = std::make_unique<NodalLoad>(type, profile);
    // Label centroids for radial directions.
    std::map<int, std::array<double, 4>> cen;
    for (std::size_t i = 0; i < m.n; ++i) {
      auto& c = cen[ctx.ps.label[i]];
      c[0] += m.X[i];
      c[1] += m.Y[i];
      c[2] += m.Z[i];
      c[3] += 1;
    }
    const auto& A = ctx.basis.area();
    for_each_loaded(ctx, region_mask(ctx, region), true, [&](std::size_t i) {
      const auto& c = cen[ctx.ps.label[i]];
      double r[3] = {m.X[i] - c[0] / c[3], m.Y[i] - c[1] / c[3], m.Z[i] - c[2] / c[3]};
      const double rl = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
      if (!(rl > 0)) return;
      for (double& v : r) v /= rl;
      if (!radial) {
        load->add(i, traction_pa * A.x[i], traction_pa * A.y[i], traction_pa * A.z[i]);
        return;
      }
      const double w = A.x[i] * r[0] + A.y[i] * r[1] + A.z[i] * r[2];
      load->add(i, traction_pa * w * r[0], traction_pa * w * r[1], traction_pa * w * r[2]);
    });
    load->check_not_empty(ctx.where);
    return load;
  }
};

std::unique_ptr<LoadSpec> read(ConfigReader& l, const SceneReadContext&) {
  auto s = std::make_unique<SurfaceRadial>();
  s->traction_pa = l.required_number("traction_pa", Range::any(), "outward traction on the surface (Pa)");
  s->radial = l.choice("direction", "normal", {"normal", "radial"},
                       "normal: consistent pleural pressure; radial: along the radius from the label centroid (seeds)") == "radial";
  return s;
}

}  // namespace

LoadEntry surface_radial_entry() {
  return {"surface_radial",
          "`traction_pa` outward on the surface, `direction` normal (the consistent pleural pressure) or radial (the seeds')", read};
}

}  // namespace lungmps::solver
