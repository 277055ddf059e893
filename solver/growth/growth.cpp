// growth "isotropic" and "aligned": each particle of the region's stress-free shape stretched over
// the profile, U(t) = I + f(t) D (Model::growth). isotropic: D = (V^(1/3) - 1) I, V the volume ratio
// given (volume_ratio), or each label's det A of its global map (volume_ratio 0, --alignment).
// aligned: D = U - I with U the symmetric stretch of each label's global map A = R U (polar
// decomposition): every shape change the map describes, not only its volume. Either way an
// inflation (or stretch) the growth describes carries no stress and the elastic solid takes only what
// it leaves. A pair's reference vector is U_ij r0_ij with D_ij the mean of its two ends', its weight
// that of |r0_ij|; a tumor not grown inside a growing lung is strained at its interface, as a stiff
// inclusion is. The work the growth does, the integral of dU/dt at fixed positions, is booked
// (Energies::growth_work). mps_song only.
#include <Eigen/Dense>
#include <cmath>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "solver/growth/growth.hpp"
#include "solver/parts.hpp"
#include "solver/region.hpp"

namespace lungmps::solver {
namespace {

using Sym = std::array<double, 6>;  // xx, yy, zz, xy, xz, yz

Sym isotropic(double volume_ratio) {
  const double d = std::cbrt(volume_ratio) - 1;
  return {d, d, d, 0, 0, 0};
}

// U - I for the symmetric stretch U of A = R U (U = (A^T A)^(1/2)).
Sym stretch_of(const Mat3d& a) {
  Eigen::Matrix3d A;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A(r, c) = a[std::size_t(3 * r + c)];
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(A.transpose() * A);
  const Eigen::Matrix3d U = es.eigenvectors() * es.eigenvalues().cwiseMax(0).cwiseSqrt().asDiagonal() * es.eigenvectors().transpose();
  return {U(0, 0) - 1, U(1, 1) - 1, U(2, 2) - 1, U(0, 1), U(0, 2), U(1, 2)};
}

struct GrowthSpecBase : GrowthSpec {
  double volume_ratio = 0;  // isotropic: 0 takes each label's from the alignment
  bool aligned = false;
  void build(BuildContext& ctx) const override {
    Model& m = ctx.model;
    if (ctx.scene.formulation != "mps_song")
      throw UsageError(ctx.where + ": growth is built into mps_song only (the formulation is " + ctx.scene.formulation + ")");
    std::vector<int> tensor_of_label(256, -1);
    if (m.growth.D.empty()) m.growth.D.push_back(Sym{0, 0, 0, 0, 0, 0});
    if (m.growth.index.empty()) {
      m.growth.index.assign(m.n, 0);
      m.growth.profile = profile;
    } else if (!(m.growth.profile.kind == profile.kind && m.growth.profile.ramp_s == profile.ramp_s &&
                 m.growth.profile.table == profile.table)) {
      throw UsageError(ctx.where + ": every growth entry must share one profile");
    }
    if (!aligned && volume_ratio > 0) {
      m.growth.D.push_back(isotropic(volume_ratio));
      std::fill(tensor_of_label.begin(), tensor_of_label.end(), int(m.growth.D.size() - 1));
    } else {
      if (!ctx.targets || ctx.targets->alignment.empty())
        throw UsageError(ctx.where + ": takes each label's stretch from its global map: give --alignment (lungmps-align)" +
                         std::string(aligned ? "" : ", or a volume_ratio"));
      const auto& T = *ctx.targets;
      for (std::size_t k = 0; k < T.labels.size(); ++k) {
        const double det = T.alignment[k].det();
        if (!(det > 0))
          throw UsageError(ctx.where + ": the global map of label " + std::to_string(T.labels[k]) + " has det " + format_number(det));
        m.growth.D.push_back(aligned ? stretch_of(T.alignment[k].A) : isotropic(det));
        tensor_of_label[T.labels[k]] = int(m.growth.D.size() - 1);
      }
    }
    if (m.growth.D.size() > 65535) throw UsageError(ctx.where + ": too many growth tensors");
    std::size_t grown = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      if (!ctx.region.contains(region, i) || tensor_of_label[ctx.ps.label[i]] < 0) continue;
      m.growth.index[i] = std::uint16_t(tensor_of_label[ctx.ps.label[i]]);
      ++grown;
    }
    if (!grown) throw UsageError(ctx.where + ": applies to no particle (its labels or region, and the aligned labels)");
  }
};

std::unique_ptr<GrowthSpec> read_isotropic(ConfigReader& c, const SceneReadContext& ctx) {
  auto s = std::make_unique<GrowthSpecBase>();
  s->volume_ratio = c.number("volume_ratio", 0, Range::closed(0, 10),
                             "the final volume over the start volume of the region's tissue (0: each label's from its global map, "
                             "--alignment's det A)");
  if (s->volume_ratio > 0 && s->volume_ratio < 0.1)
    c.fail("volume_ratio", "= " + format_number(s->volume_ratio) + " must be 0 or in [0.1, 10]");
  s->profile = read_profile(c, ctx.scene.end_time_s, ctx.base_dir);
  return s;
}

std::unique_ptr<GrowthSpec> read_aligned(ConfigReader& c, const SceneReadContext& ctx) {
  auto s = std::make_unique<GrowthSpecBase>();
  s->aligned = true;
  s->profile = read_profile(c, ctx.scene.end_time_s, ctx.base_dir);
  return s;
}

}  // namespace

GrowthEntry isotropic_growth_entry() {
  return {
      "isotropic",
      "the stress-free size grown by the linear stretch `volume_ratio`^(1/3) over a time profile (0: each label's volume ratio from its "
      "global map, `--alignment`): an inflation that carries no stress (mps_song)",
      read_isotropic};
}

GrowthEntry aligned_growth_entry() {
  return {"aligned",
          "the stress-free shape stretched by each label's global map's symmetric stretch (A = R U, `--alignment`) over a time profile: "
          "every shape change the map describes carries no stress, the elastic solid takes the residual (mps_song)",
          read_aligned};
}

}  // namespace lungmps::solver
