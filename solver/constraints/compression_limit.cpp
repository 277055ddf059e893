// compression_limit: no reference pair of the region shorter than `min_ratio` of its reference
// length. After each drift, every pair (i, j) of the model's reference pairs with
// |x_j - x_i| < rho |X_j - X_i| is pushed apart along e = (x_j - x_i) / |x_j - x_i| to rho |X_j - X_i|,
// the correction shared in inverse proportion to the masses (dx_i = -c m_j / (m_i + m_j) e,
// dx_j = +c m_i / (m_i + m_j) e), and the pair's approach velocity along e is removed (a perfectly
// inelastic contact: the momentum is kept, the kinetic energy (1/2) m_i m_j / (m_i + m_j) v_n^2 is
// dissipated). A position projection, not a penalty force: dt is unaffected. Its work, the last
// forces' over the corrections, is booked as constraint work and the kinetic energy as dissipated,
// so the energy balance closes. Where it acts it is a contact, not tissue: a lattice ridge one site
// wide that the elastic response would crush (the voxel staircase of a mask at the lattice spacing)
// stops at rho instead of folding; a run in which it never acts has the same bits as one without it.
// Pairs with a fixed component at either end are left to the fixed constraint. The search for
// compressed pairs runs side by side over fixed blocks of rows, the corrections in row order: the
// same bits at any team size.
#include <algorithm>
#include <cmath>

#include "solver/constraints/constraints.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

class CompressionLimit final : public Constraint {
 public:
  double ratio = 0.5;
  int passes = 1;
  std::vector<std::uint8_t> in;  // 1 for the region's particles (those with a fixed component are skipped)
  std::size_t count = 0;
  std::string type() const override { return "compression_limit"; }
  std::size_t particles() const override { return count; }
  void apply(const Model& m, State& s, double t, const Forces& f, double& work, double& lost) const override {
    // The fixed components are known once every constraint is built: read them here.
    auto use = [&](std::size_t i) { return in[i] && m.fixed_mask[i] == 0; };
    const auto& nb = m.pairs;
    const double r2 = ratio * ratio;
    for (int pass = 0; pass < passes; ++pass) {
      // The compressed pairs, found side by side over fixed blocks of rows (entries q in row order).
      const long blocks = long((m.n + kSumBlock - 1) / kSumBlock);
      std::vector<std::vector<std::uint64_t>> found(static_cast<std::size_t>(blocks));
#pragma omp parallel for schedule(static)
      for (long b = 0; b < blocks; ++b) {
        const std::size_t end = std::min(m.n, std::size_t(b + 1) * kSumBlock);
        for (std::size_t i = std::size_t(b) * kSumBlock; i < end; ++i) {
          if (!use(i)) continue;
          for (auto q = nb.start[i]; q < nb.start[i + 1]; ++q) {
            const std::size_t j = nb.index[q];
            if (!use(j)) continue;
            const double dx = s.x[j] - s.x[i], dy = s.y[j] - s.y[i], dz = s.z[j] - s.z[i];
            const double c = m.pair_growth(i, j, t);
            const double X = c * (m.X[j] - m.X[i]), Y = c * (m.Y[j] - m.Y[i]), Z = c * (m.Z[j] - m.Z[i]);
            if (dx * dx + dy * dy + dz * dz < r2 * (X * X + Y * Y + Z * Z)) found[std::size_t(b)].push_back(q);
          }
        }
      }
      std::size_t n_found = 0;
      for (const auto& v : found) n_found += v.size();
      if (n_found == 0) return;
      // The corrections, one pair after the other in row order (a pair corrected earlier in the
      // pass may have moved an end of a later one: each is measured again).
      double w = 0, l = 0;
      std::size_t row = 0;
      for (const auto& v : found)
        for (auto q : v) {
          while (nb.start[row + 1] <= q) ++row;
          const std::size_t i = row, j = nb.index[q];
          const double cg = m.pair_growth(i, j, t);
          const double X = cg * (m.X[j] - m.X[i]), Y = cg * (m.Y[j] - m.Y[i]), Z = cg * (m.Z[j] - m.Z[i]);
          const double want = ratio * std::sqrt(X * X + Y * Y + Z * Z);
          double ex = s.x[j] - s.x[i], ey = s.y[j] - s.y[i], ez = s.z[j] - s.z[i];
          const double len = std::sqrt(ex * ex + ey * ey + ez * ez);
          if (len >= want) continue;
          if (len > 1e-12 * want) {
            ex /= len, ey /= len, ez /= len;
          } else {  // coincident ends: apart along the reference direction
            const double L = want / ratio;
            ex = X / L, ey = Y / L, ez = Z / L;
          }
          const double mi = m.mass[i], mj = m.mass[j], mt = mi + mj;
          const double c = want - len, ci = -c * mj / mt, cj = c * mi / mt;
          w += (f.fx[i] * ex + f.fy[i] * ey + f.fz[i] * ez) * ci + (f.fx[j] * ex + f.fy[j] * ey + f.fz[j] * ez) * cj;
          s.x[i] += ci * ex, s.y[i] += ci * ey, s.z[i] += ci * ez;
          s.x[j] += cj * ex, s.y[j] += cj * ey, s.z[j] += cj * ez;
          const double vn = (s.vx[j] - s.vx[i]) * ex + (s.vy[j] - s.vy[i]) * ey + (s.vz[j] - s.vz[i]) * ez;
          if (vn < 0) {  // approaching: the normal relative velocity removed, the momentum kept
            const double mu = mi * mj / mt;
            l += 0.5 * mu * vn * vn;
            const double di = vn * mj / mt, dj = -vn * mi / mt;
            s.vx[i] += di * ex, s.vy[i] += di * ey, s.vz[i] += di * ez;
            s.vx[j] += dj * ex, s.vy[j] += dj * ey, s.vz[j] += dj * ez;
          }
        }
      work += w;
      lost += l;
    }
  }
};

struct CompressionLimitSpec final : ConstraintSpec {
  double min_ratio = 0.5;
  int passes = 1;
  double compression_floor() const override { return min_ratio; }
  std::unique_ptr<Constraint> build(BuildContext& ctx) const override {
    auto c = std::make_unique<CompressionLimit>();
    c->ratio = min_ratio;
    c->passes = passes;
    const Model& m = ctx.model;
    c->in.assign(m.n, 0);
    for (std::size_t i = 0; i < m.n; ++i)
      if (ctx.region.contains(region, i)) c->in[i] = 1, ++c->count;
    check_applies(c->count, ctx.where);
    return c;
  }
};

std::unique_ptr<ConstraintSpec> read(ConfigReader& c, const SceneReadContext&) {
  auto s = std::make_unique<CompressionLimitSpec>();
  s->min_ratio =
      c.number("min_ratio", 0.5, Range::open(0, 1), "the shortest a reference pair may get, as a fraction of its reference length");
  s->passes = int(c.integer("passes", 1, 1, 10, "correction passes over the compressed pairs after each drift"));
  return s;
}

}  // namespace

ConstraintEntry compression_limit_entry() {
  return {"compression_limit", "no reference pair shorter than `min_ratio` of its length (an inelastic contact; dt unaffected)", read};
}

}  // namespace lungmps::solver
