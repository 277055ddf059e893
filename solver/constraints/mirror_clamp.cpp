// mirror_clamp: a clamped plane, u = 0 on it with the strain across it free (a finite-element
// clamp), by ghost particles. The region's particles behind the plane (X - P) . n < 0 are held as
// the odd reflection of their mirror images in the body, u_g = -u(S X_g) and v_g = -v(S X_g),
// S the reflection about the plane: the displacement field continued through the wall is then
// smooth to first order (u = 0 on the plane, du/dn even), so the particles beside the wall read
// the strain a clamped body has there. Fixed layers that do not move (`fixed`) are a wall of the
// same material instead, whose cells deform beside the root and soften the clamp by about a
// spacing (docs/study.md: the clamped block and the cantilever against CalculiX).
// Every ghost needs its mirror image among the body's particles (a lattice with the plane on a
// cell face), or, with "unmirrored": "hold", one without is held fixed (where the body behind the
// plane overhangs the body in front, as a lung's apex band may); a ghost's spin and rotation stay at rest. As it is, for static answers
// (the relax integrator; the scene reader refuses another): the ghosts take no force back to their images, so the coupling is not
// variational, and a dynamic run gains energy until it tears (every formulation: docs/study.md). "variational": true (tl_corrected) leaves
// the ghosts' own strain energy out and hands each ghost's force to its image, f_p -= f_g (the chain rule of x_g = X_g - u_p):
// energy-conserving, for dynamic runs (the cantilever's period within 0.25 % of CalculiX at 5 across with quadratic_cell), but wrong where
// a loaded surface meets the plane (the sphere's held cap: docs/study.md). The work of the last forces over the ghosts' moves and the
// kinetic energy given to them are booked as constraint work.
#include <cmath>
#include <unordered_map>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

class MirrorClamp final : public Constraint {
 public:
  std::vector<std::size_t> ghost, image;
  std::size_t held = 0;      // particles behind the plane without an image, held fixed ("unmirrored": "hold")
  bool variational = false;  // tl_corrected: the ghosts stress-free, their forces handed to the images
  std::string type() const override { return "mirror_clamp"; }
  void transfer_forces(Forces& f) const override {
    if (!variational) return;
    // x_g = X_g - (x_p - X_p): dE/dx_p gains -dE/dx_g, f_p -= f_g.
    for (std::size_t k = 0; k < ghost.size(); ++k) {
      const std::size_t g = ghost[k], p = image[k];
      f.fx[p] -= f.fx[g], f.fy[p] -= f.fy[g], f.fz[p] -= f.fz[g];
      f.fx[g] = f.fy[g] = f.fz[g] = 0;
    }
  }
  std::size_t particles() const override { return ghost.size() + held; }
  void apply(const Model& m, State& s, double, const Forces& f, double& work, double& lost) const override {
    (void)lost;
    double w = 0;
    for (std::size_t k = 0; k < ghost.size(); ++k) {
      const std::size_t g = ghost[k], p = image[k];
      const double x = m.X[g] - (s.x[p] - m.X[p]), y = m.Y[g] - (s.y[p] - m.Y[p]), z = m.Z[g] - (s.z[p] - m.Z[p]);
      w += f.fx[g] * (x - s.x[g]) + f.fy[g] * (y - s.y[g]) + f.fz[g] * (z - s.z[g]);
      const double ke0 = s.vx[g] * s.vx[g] + s.vy[g] * s.vy[g] + s.vz[g] * s.vz[g];
      s.x[g] = x, s.y[g] = y, s.z[g] = z;
      s.vx[g] = -s.vx[p], s.vy[g] = -s.vy[p], s.vz[g] = -s.vz[p];
      w += 0.5 * m.mass[g] * (s.vx[g] * s.vx[g] + s.vy[g] * s.vy[g] + s.vz[g] * s.vz[g] - ke0);
    }
    work += w;
  }
};

struct MirrorClampSpec final : ConstraintSpec {
  std::array<double, 3> point_mm{0, 0, 0}, normal{0, 0, 1};
  bool variational = false;
  bool hold_unmirrored = false;
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    Model& m = ctx.model;
    auto c = std::make_unique<MirrorClamp>();
    const double P[3] = {units::mm_to_si(point_mm[0]), units::mm_to_si(point_mm[1]), units::mm_to_si(point_mm[2])};
    const double h = m.dl;
    // The reference positions hashed on a grid of one spacing; an image is looked up in its cell
    // and the 26 around it.
    auto cell = [&](double v) { return long(std::floor(v / h)); };
    auto key = [](long a, long b, long d) { return (a * 73856093L) ^ (b * 19349663L) ^ (d * 83492791L); };
    std::unordered_multimap<long, std::size_t> grid;
    for (std::size_t i = 0; i < m.n; ++i) grid.emplace(key(cell(m.X[i]), cell(m.Y[i]), cell(m.Z[i])), i);
    for (std::size_t g = 0; g < m.n; ++g) {
      if (!ctx.region.contains(region, g)) continue;
      const double d = (m.X[g] - P[0]) * normal[0] + (m.Y[g] - P[1]) * normal[1] + (m.Z[g] - P[2]) * normal[2];
      if (d >= 0) continue;
      const double q[3] = {m.X[g] - 2 * d * normal[0], m.Y[g] - 2 * d * normal[1], m.Z[g] - 2 * d * normal[2]};
      std::size_t best = m.n;
      double best_r2 = 1e-6 * h * h;  // within a thousandth of a spacing
      for (long a = -1; a <= 1; ++a)
        for (long b = -1; b <= 1; ++b)
          for (long e = -1; e <= 1; ++e) {
            const auto range = grid.equal_range(key(cell(q[0]) + a, cell(q[1]) + b, cell(q[2]) + e));
            for (auto it = range.first; it != range.second; ++it) {
              const std::size_t j = it->second;
              const double r2 = (m.X[j] - q[0]) * (m.X[j] - q[0]) + (m.Y[j] - q[1]) * (m.Y[j] - q[1]) + (m.Z[j] - q[2]) * (m.Z[j] - q[2]);
              if (r2 < best_r2) best_r2 = r2, best = j;
            }
          }
      if (best == m.n && hold_unmirrored) {
        m.fixed_mask[g] = 7;  // held where it is, as `fixed` holds it
        ++c->held;
        continue;
      }
      if (best == m.n)
        throw UsageError(ctx.where + ": the particle at (" + std::to_string(units::si_to_mm(m.X[g])) + ", " +
                         std::to_string(units::si_to_mm(m.Y[g])) + ", " + std::to_string(units::si_to_mm(m.Z[g])) +
                         ") mm behind the plane has no mirror image in the body (a mirror clamp needs the particles "
                         "mirrored about the plane: a lattice with the plane on a cell face; \"unmirrored\": \"hold\" holds "
                         "such particles fixed instead)");
      c->ghost.push_back(g);
      c->image.push_back(best);
    }
    check_applies(c->ghost.size() + c->held, ctx.where);
    for (std::size_t k = 0; k < c->ghost.size(); ++k) {
      const std::size_t p = c->image[k];
      const double d = (m.X[p] - P[0]) * normal[0] + (m.Y[p] - P[1]) * normal[1] + (m.Z[p] - P[2]) * normal[2];
      if (d <= 0) throw UsageError(ctx.where + ": a ghost's mirror image lies on the plane");
      m.fixed_mask[c->ghost[k]] = 7;  // the kick skips the ghosts: apply() sets them
    }
    c->variational = variational;
    if (c->variational) {
      if (m.stress_free.empty()) m.stress_free.assign(m.n, 0);
      for (auto g : c->ghost) m.stress_free[g] = 1;
    }
    return c;
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext& ctx) {
  auto s = std::make_unique<MirrorClampSpec>();
  s->point_mm = required_vector3(c, "point_mm", "a point of the clamped plane (mm, patient frame)");
  const auto n = required_vector3(c, "normal", "the plane's normal, pointing into the body");
  const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (!(len > 0)) c.fail("normal", "must not be zero");
  s->normal = {n[0] / len, n[1] / len, n[2] / len};
  s->variational = c.boolean("variational", false,
                             "tl_corrected: the ghosts without strain energy of their own and their forces handed to their images "
                             "(energy-conserving: dynamic runs; false: static answers with the relax integrator)");
  s->hold_unmirrored = c.choice("unmirrored", "error", {"error", "hold"},
                                "a particle behind the plane without a mirror image: an error (the plane off the cell faces), "
                                "or held fixed where it is (a body whose section narrows towards the plane, a lung's apex band)") == "hold";
  if (s->variational && ctx.scene.formulation != "tl_corrected")
    c.fail("variational", "needs the tl_corrected formulation (its ghosts' stress is left out), not " + ctx.scene.formulation);
  if (!s->variational && ctx.scene.integrator != "relax")
    c.fail("type", "= \"mirror_clamp\" needs the relax integrator (a static answer), not " + ctx.scene.integrator +
                       ": its ghosts take no force back, and a dynamic run gains energy until it tears (docs/study.md); for a "
                       "dynamic run use \"variational\": true (tl_corrected) or fixed");
  return s;
}

}  // namespace

ConstraintEntry mirror_clamp_entry() {
  return {"mirror_clamp",
          "a clamped plane (`point_mm`, `normal` into the body): the particles behind it are ghosts, the odd reflection of "
          "their mirror images (u = 0 on the plane, the strain across it free); the relax integrator only, unless `variational` "
          "(tl_corrected: energy-conserving)",
          read};
}

}  // namespace lungmps::solver
