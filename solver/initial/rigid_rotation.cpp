// rigid_rotation: the region spinning about a centre c at angular velocity w,
// v_i = w x (X_i - c), c the region's centroid unless centre_mm is given; rotational formulations
// also get the particles' own spin w_i = w.
#include "particles/units.hpp"
#include "solver/initial/initial.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

struct RigidRotation final : InitialSpec {
  double w[3] = {0, 0, 0};
  bool has_centre = false;
  double centre_mm[3] = {0, 0, 0};
  void apply(const BuildContext& ctx, State& s) const override {
    const Model& m = ctx.model;
    double c[3] = {units::mm_to_si(centre_mm[0]), units::mm_to_si(centre_mm[1]), units::mm_to_si(centre_mm[2])};
    if (!has_centre) {
      double sum[4] = {0, 0, 0, 0};
      for (std::size_t i = 0; i < m.n; ++i)
        if (ctx.region.contains(region, i)) {
          sum[0] += m.X[i];
          sum[1] += m.Y[i];
          sum[2] += m.Z[i];
          sum[3] += 1;
        }
      for (int a = 0; a < 3; ++a) c[a] = sum[3] > 0 ? sum[a] / sum[3] : 0;
    }
    for (std::size_t i = 0; i < m.n; ++i) {
      if (!ctx.region.contains(region, i)) continue;
      const double r[3] = {m.X[i] - c[0], m.Y[i] - c[1], m.Z[i] - c[2]};
      set_velocity(m, s, i, w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]);
      if (s.has_rotation() && m.fixed_mask[i] != 7) {
        s.wx[i] = w[0];
        s.wy[i] = w[1];
        s.wz[i] = w[2];
      }
    }
  }
};

std::unique_ptr<InitialSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<RigidRotation>();
  const auto w = required_vector3(c, "angular_velocity_rad_s", "angular velocity (rad/s, patient frame)");
  for (int a = 0; a < 3; ++a) s->w[a] = w[std::size_t(a)];
  if (c.has("centre_mm")) {
    const auto p = c.numbers("centre_mm", {}, 3, Range::any(), "centre of rotation (mm; default the region's centroid)");
    for (int a = 0; a < 3; ++a) s->centre_mm[a] = p[std::size_t(a)];
    s->has_centre = true;
  }
  return s;
}

}  // namespace

InitialEntry rigid_rotation_entry() {
  return {"rigid_rotation", "the region spinning at `angular_velocity_rad_s` about `centre_mm` (default its centroid)", read};
}

}  // namespace lungmps::solver
