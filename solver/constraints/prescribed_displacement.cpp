// prescribed_displacement: the selected particles follow x_i(t) = X_i + s(t) u(X_i),
// v_i = s'(t) u(X_i), u a displacement field given by the caller (e.g. a deformable registration of
// the start and end CTs; mm on an image grid, sampled trilinearly at the reference positions), s the
// profile. They are held for the integrators (no force moves them: model.fixed_mask 7) and set
// after each drift; the work their motion does on the rest is booked as constraint work.
// "components": "normal" is frictionless sliding contact with a moving wall: each surface particle
// is moved only along its outward normal n (the reference one), after each drift
//   x += ((X + s(t) u(X) - x) . n) n,   v += ((s'(t) u(X) - v) . n) n,
// its tangential motion free (model.fixed_mask 0: the forces move it along the wall).
#include <cmath>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "particles/voxelize.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

class Prescribed final : public Constraint {
 public:
  Profile profile;
  double h = 1e-6;  // the profile's derivative by central differences over +-h (s)
  std::vector<std::uint32_t> idx;
  std::vector<double> ux, uy, uz;  // m, full scale
  std::vector<float> nx, ny, nz;   // sliding: the unit normal along which it is moved; 0: every component
  std::string type() const override { return "prescribed_displacement"; }
  std::size_t particles() const override { return idx.size(); }
  std::size_t prescribed() const override { return idx.size(); }
  void apply(const Model& m, State& s, double t, const Forces& F, double& work, double&) const override {
    const double f = profile.factor(t);
    const double df = profile.rate(t, h);
    double w = 0;
    for (std::size_t q = 0; q < idx.size(); ++q) {
      const auto i = idx[q];
      const double tx = m.X[i] + f * ux[q], ty = m.Y[i] + f * uy[q], tz = m.Z[i] + f * uz[q];
      const bool forces = F.fx.size() == m.n;
      if (nx.empty() || (nx[q] == 0 && ny[q] == 0 && nz[q] == 0)) {
        if (forces) w += F.fx[i] * (tx - s.x[i]) + F.fy[i] * (ty - s.y[i]) + F.fz[i] * (tz - s.z[i]);
        s.x[i] = tx;
        s.y[i] = ty;
        s.z[i] = tz;
        s.vx[i] = df * ux[q];
        s.vy[i] = df * uy[q];
        s.vz[i] = df * uz[q];
        continue;
      }
      const double n0 = nx[q], n1 = ny[q], n2 = nz[q];
      const double d = (tx - s.x[i]) * n0 + (ty - s.y[i]) * n1 + (tz - s.z[i]) * n2;
      if (forces) w += d * (F.fx[i] * n0 + F.fy[i] * n1 + F.fz[i] * n2);
      s.x[i] += d * n0;
      s.y[i] += d * n1;
      s.z[i] += d * n2;
      const double dv = (df * ux[q] - s.vx[i]) * n0 + (df * uy[q] - s.vy[i]) * n1 + (df * uz[q] - s.vz[i]) * n2;
      s.vx[i] += dv * n0;
      s.vy[i] += dv * n1;
      s.vz[i] += dv * n2;
    }
    work += w;
  }
};

struct PrescribedSpec final : ConstraintSpec {
  Profile profile;
  bool surface_only = true, include_open = false, sliding = false;
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    if (!ctx.displacement_mm || ctx.displacement_mm->data.empty())
      throw UsageError(ctx.where + " needs a displacement field: give --target-displacement");
    const auto& ps = ctx.ps;
    const Model& m = ctx.model;
    auto pr = std::make_unique<Prescribed>();
    pr->profile = profile;
    pr->h = 1e-6 * std::max(1.0, ctx.scene.end_time_s);
    const auto& g = ctx.displacement_mm->grid;
    std::size_t outside = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      if ((surface_only && !ps.surface[i]) || (ps.surface[i] == kOpenSurface && !include_open) || !ctx.region.contains(region, i)) continue;
      const Vec3d X{units::si_to_mm(m.X[i]), units::si_to_mm(m.Y[i]), units::si_to_mm(m.Z[i])};
      std::size_t lin;
      if (!g.nearest_voxel(X, &lin)) ++outside;
      const auto u = sample_vector(*ctx.displacement_mm, X);
      pr->idx.push_back(std::uint32_t(i));
      pr->ux.push_back(units::mm_to_si(u[0]));
      pr->uy.push_back(units::mm_to_si(u[1]));
      pr->uz.push_back(units::mm_to_si(u[2]));
      const double nn =
          ps.surface[i] ? std::sqrt(double(ps.nx[i]) * ps.nx[i] + double(ps.ny[i]) * ps.ny[i] + double(ps.nz[i]) * ps.nz[i]) : 0;
      if (sliding && nn > 0) {
        pr->nx.push_back(float(ps.nx[i] / nn));
        pr->ny.push_back(float(ps.ny[i] / nn));
        pr->nz.push_back(float(ps.nz[i] / nn));
      } else {
        if (sliding) pr->nx.push_back(0), pr->ny.push_back(0), pr->nz.push_back(0);
        ctx.model.fixed_mask[i] = 7;
      }
    }
    if (outside * 20 > pr->idx.size())
      throw UsageError(ctx.where + ": " + std::to_string(outside) + " of " + std::to_string(pr->idx.size()) +
                       " particles lie outside the displacement field's grid (another frame?)");
    check_applies(pr->idx.size(), ctx.where);
    return pr;
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext& ctx) {
  auto s = std::make_unique<PrescribedSpec>();
  s->surface_only =
      c.boolean("surface_only", true, "true: the surface particles only (the interior follows by elasticity); false: every particle");
  s->include_open = c.boolean("include_open", false,
                              "also the open surface (tissue cut by the image or --open: surface = 2), where a CT "
                              "registration still sees the motion but a mask's cut face is not a boundary");
  s->sliding = c.choice("components", "all", {"all", "normal"},
                        "all: each particle moved along the whole field; normal: a surface particle along its outward normal only "
                        "(frictionless sliding along a moving wall)") == "normal";
  s->profile = read_profile(c, ctx.scene.end_time_s, ctx.base_dir);
  return s;
}

}  // namespace

ConstraintEntry prescribed_displacement_entry() {
  return {"prescribed_displacement",
          "particles moved along `--target-displacement`, x = X + s(t) u(X) (`surface_only`, `include_open`, `components` all or "
          "normal: sliding, a time profile)",
          read};
}

}  // namespace lungmps::solver
