// rib_cage (solver.md 9): after each drift the LR and AP displacement of the region's (surface)
// particles is clamped, |u_x| <= lr_mm and |u_y| <= ap_mm, and the velocity component that points
// further out is zeroed; SI is free. No penalty forces, so dt is unaffected. The projection is not
// energy-neutral: the work of the last forces over the position correction is booked as
// constraint work and the kinetic energy removed as dissipated, so the energy balance still closes.
#include "particles/units.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

class RibCage final : public Constraint {
 public:
  std::vector<std::uint32_t> idx;
  double cap_x = 0, cap_y = 0;  // m
  std::string type() const override { return "rib_cage"; }
  std::size_t particles() const override { return idx.size(); }
  void apply(const Model& m, State& s, double, const Forces& f, double& work, double& lost) const override {
    double w = 0, l = 0;
    for (auto i : idx) {
      const double ux = s.x[i] - m.X[i], uy = s.y[i] - m.Y[i];
      const double mass = m.mass[i];
      if (ux > cap_x || ux < -cap_x) {
        const double nx = m.X[i] + (ux > 0 ? cap_x : -cap_x);
        w += f.fx[i] * (nx - s.x[i]);
        s.x[i] = nx;
        if (s.vx[i] * ux > 0) {
          l += 0.5 * mass * s.vx[i] * s.vx[i];
          s.vx[i] = 0;
        }
      }
      if (uy > cap_y || uy < -cap_y) {
        const double ny = m.Y[i] + (uy > 0 ? cap_y : -cap_y);
        w += f.fy[i] * (ny - s.y[i]);
        s.y[i] = ny;
        if (s.vy[i] * uy > 0) {
          l += 0.5 * mass * s.vy[i] * s.vy[i];
          s.vy[i] = 0;
        }
      }
    }
    work += w;
    lost += l;
  }
};

struct RibCageSpec final : ConstraintSpec {
  double lr_mm = 2, ap_mm = 4;
  bool surface_only = true;
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    auto rc = std::make_unique<RibCage>();
    rc->cap_x = units::mm_to_si(lr_mm);
    rc->cap_y = units::mm_to_si(ap_mm);
    for (std::size_t i = 0; i < ctx.model.n; ++i)
      if ((!surface_only || ctx.ps.surface[i]) && ctx.region.contains(region, i)) rc->idx.push_back(std::uint32_t(i));
    check_applies(rc->idx.size(), ctx.where);
    return rc;
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<RibCageSpec>();
  s->lr_mm = c.number("lr_mm", 2, Range::non_negative(), "largest LR surface displacement (mm)");
  s->ap_mm = c.number("ap_mm", 4, Range::non_negative(), "largest AP surface displacement (mm)");
  s->surface_only = c.boolean("surface_only", true, "limit surface particles only");
  return s;
}

}  // namespace

ConstraintEntry rib_cage_entry() { return {"rib_cage", "LR / AP surface displacement capped at `lr_mm` / `ap_mm`, SI free", read}; }

}  // namespace lungmps::solver
