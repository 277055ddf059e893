// centroid_path: each label's rigid translation set by its targets, not by the balance of its
// pulls. The mass centroid of the label's free particles follows c(t) = c0 + s(t) D, D the shift
// of the label's centroid from its start surface to its end surface (the regions inside the
// target fields, TargetSurfaces: start_sdf_mm <= 0 and sdf_mm <= 0), s the profile: after each
// drift the label's free particles are shifted by c(t) - c and their velocities by s'(t) D - v_c
// (v_c their mean velocity), a rigid correction that leaves the shape to the loads; `components`
// limits it to some axes (z: the SI translation the diaphragm sets). Its work, the last forces'
// over the shift and the kinetic energy the velocity correction adds, is booked as constraint work.
#include <cmath>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

// The centroid (m) of the voxels where a field is <= 0.
std::array<double, 3> inside_centroid(const Volume<float>& f, bool* any) {
  double s[4] = {0, 0, 0, 0};
  for (std::size_t k = 0; k < f.grid.size[2]; ++k)
    for (std::size_t j = 0; j < f.grid.size[1]; ++j)
      for (std::size_t i = 0; i < f.grid.size[0]; ++i)
        if (f.at(i, j, k) <= 0) {
          const auto p = f.grid.to_physical(double(i), double(j), double(k));
          for (int a = 0; a < 3; ++a) s[a] += p[std::size_t(a)];
          s[3] += 1;
        }
  *any = s[3] > 0;
  return {units::mm_to_si(s[0] / std::max(s[3], 1.0)), units::mm_to_si(s[1] / std::max(s[3], 1.0)),
          units::mm_to_si(s[2] / std::max(s[3], 1.0))};
}

class CentroidPath final : public Constraint {
 public:
  struct Group {
    std::uint8_t label = 0;
    std::vector<std::uint32_t> idx;  // the label's free particles
    double shift[3] = {0, 0, 0};     // D (m)
  };
  Profile profile;
  double h = 1e-6;
  bool axis[3] = {true, true, true};  // the components corrected
  std::vector<Group> groups;
  std::string type() const override { return "centroid_path"; }
  std::size_t particles() const override {
    std::size_t n = 0;
    for (const auto& g : groups) n += g.idx.size();
    return n;
  }
  void apply(const Model& m, State& s, double t, const Forces& f, double& work, double&) const override {
    const double sf = profile.factor(t);
    const double ds = profile.rate(t, h);
    for (const auto& g : groups) {
      double mass = 0, d[3] = {0, 0, 0}, v[3] = {0, 0, 0};
      for (auto i : g.idx) {
        const double mi = m.mass[i];
        mass += mi;
        d[0] += mi * (s.x[i] - m.X[i]);
        d[1] += mi * (s.y[i] - m.Y[i]);
        d[2] += mi * (s.z[i] - m.Z[i]);
        v[0] += mi * s.vx[i];
        v[1] += mi * s.vy[i];
        v[2] += mi * s.vz[i];
      }
      double dx[3], dv[3];
      for (int a = 0; a < 3; ++a) {
        dx[a] = axis[a] ? sf * g.shift[a] - d[a] / mass : 0.0;
        dv[a] = axis[a] ? ds * g.shift[a] - v[a] / mass : 0.0;
      }
      double w = 0, ke0 = 0, ke1 = 0;
      for (auto i : g.idx) {
        const double mi = m.mass[i];
        w += f.fx[i] * dx[0] + f.fy[i] * dx[1] + f.fz[i] * dx[2];
        ke0 += 0.5 * mi * (s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i]);
        s.x[i] += dx[0];
        s.y[i] += dx[1];
        s.z[i] += dx[2];
        s.vx[i] += dv[0];
        s.vy[i] += dv[1];
        s.vz[i] += dv[2];
        ke1 += 0.5 * mi * (s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i]);
      }
      // The constraint's own work: that of the last forces over the shift (booked as the others'),
      // and the kinetic energy its velocity correction puts in.
      work += w - (ke1 - ke0);
    }
  }
};

struct CentroidPathSpec final : ConstraintSpec {
  Profile profile;
  std::string components = "xyz";
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    if (!ctx.targets || ctx.targets->labels.empty())
      throw UsageError(ctx.where + " needs the target surfaces: give the end-state labels (--target-labels)");
    const auto& T = *ctx.targets;
    const auto& ps = ctx.ps;
    const Model& m = ctx.model;
    auto c = std::make_unique<CentroidPath>();
    c->profile = profile;
    for (int a = 0; a < 3; ++a) c->axis[a] = components.find(char('x' + a)) != std::string::npos;
    c->h = 1e-6 * std::max(1.0, ctx.scene.end_time_s);
    for (std::size_t k = 0; k < T.labels.size(); ++k) {
      CentroidPath::Group g;
      g.label = T.labels[k];
      double c0[3] = {0, 0, 0}, n0 = 0;
      for (std::size_t i = 0; i < m.n; ++i) {
        if (ps.label[i] != g.label || !ctx.region.contains(region, i)) continue;
        c0[0] += m.X[i], c0[1] += m.Y[i], c0[2] += m.Z[i], n0 += 1;
        if (m.fixed_mask[i] == 0) g.idx.push_back(std::uint32_t(i));
      }
      if (g.idx.empty()) continue;
      bool any_end = false, any_start = false;
      const auto e = inside_centroid(T.sdf_mm[k], &any_end);
      std::array<double, 3> s0{c0[0] / n0, c0[1] / n0, c0[2] / n0};
      if (k < T.start_sdf_mm.size()) s0 = inside_centroid(T.start_sdf_mm[k], &any_start);
      if (!any_end) throw UsageError(ctx.where + ": label " + std::to_string(g.label) + " has no end surface");
      for (int a = 0; a < 3; ++a) g.shift[a] = e[std::size_t(a)] - s0[std::size_t(a)];
      c->groups.push_back(std::move(g));
    }
    check_applies(c->particles(), ctx.where);
    return c;
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext& ctx) {
  auto s = std::make_unique<CentroidPathSpec>();
  s->components =
      c.text("components", "xyz", "the components of the centroid set by the targets: any of x, y, z (the rest left to the loads)");
  if (s->components.empty() || s->components.find_first_not_of("xyz") != std::string::npos)
    c.fail("components", "= \"" + s->components + "\" must be letters from x, y, z");
  s->profile = read_profile(c, ctx.scene.end_time_s, ctx.base_dir);
  return s;
}

}  // namespace

ConstraintEntry centroid_path_entry() {
  return {"centroid_path",
          "each label's mass centroid moved along its target surfaces' centroid shift (a rigid correction; a time profile)", read};
}

}  // namespace lungmps::solver
