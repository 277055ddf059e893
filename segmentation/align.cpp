// Global alignment of label surfaces (align.hpp): the maps, their parts, and the stages per label
// (the fit itself in align_fit.cpp).
#include "segmentation/align.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "segmentation/align_fit.hpp"

namespace lungmps::seg {

using namespace align_fit;

Vec3d AffineMap::apply(const Vec3d& x) const {
  Vec3d y;
  for (int r = 0; r < 3; ++r) {
    double s = centre[std::size_t(r)] + t[std::size_t(r)];
    for (int c = 0; c < 3; ++c) s += A[std::size_t(3 * r + c)] * (x[std::size_t(c)] - centre[std::size_t(c)]);
    y[std::size_t(r)] = s;
  }
  return y;
}

Vec3d AffineMap::apply_inverse(const Vec3d& y) const {
  const V3 z = to_eigen(A).lu().solve(to_eigen(y) - to_eigen(centre) - to_eigen(t)) + to_eigen(centre);
  return from_eigen(z);
}

double AffineMap::det() const { return to_eigen(A).determinant(); }

AffineParts decompose(const AffineMap& m) {
  AffineParts out;
  const M3 A = to_eigen(m.A);
  out.volume_ratio = A.determinant();
  // A = U S V^T = (U V^T)(V S V^T): R = U V^T, the stretch V S V^T.
  Eigen::JacobiSVD<M3> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  M3 U = svd.matrixU(), V = svd.matrixV();
  V3 S = svd.singularValues();
  if ((U * V.transpose()).determinant() < 0) {  // a reflection: the rotation nearest to it, the smallest stretch negative
    U.col(2) = -U.col(2);
    S[2] = -S[2];
  }
  const M3 R = U * V.transpose();
  const M3 St = V * S.asDiagonal() * V.transpose();
  const Eigen::AngleAxisd aa(R);
  out.rotation_deg = aa.angle() * 180 / M_PI;
  out.rotation_axis = from_eigen(aa.angle() > 1e-12 ? V3(aa.axis()) : V3(0, 0, 1));
  Eigen::SelfAdjointEigenSolver<M3> es(St);
  out.stretches = from_eigen(es.eigenvalues());
  out.stretch_axes = from_eigen(es.eigenvectors());
  return out;
}

AlignParams read_align_params(ConfigReader& r) {
  AlignParams p;
  p.model = r.text("model", p.model, "the last stage fitted to each lung: translation, rigid or affine");
  if (p.model != "translation" && p.model != "rigid" && p.model != "affine")
    r.fail("model", "= \"" + p.model + "\" is not one of: translation, rigid, affine");
  p.tumor_model = r.text("tumor_model", p.tumor_model, "the last stage fitted to the tumor (label 4): translation, rigid or affine");
  if (p.tumor_model != "translation" && p.tumor_model != "rigid" && p.tumor_model != "affine")
    r.fail("tumor_model", "= \"" + p.tumor_model + "\" is not one of: translation, rigid, affine");
  p.robust_mm = r.number("robust_mm", p.robust_mm, Range::positive(),
                         "scale of the Cauchy weights (mm): a surface point whose mismatch is several times this counts little");
  p.border_mm = r.number("border_mm", p.border_mm, Range::non_negative(),
                         "a surface point mapped within this of the other image's edge is left out (mm): an open face is not a surface");
  p.closing_mm = r.number("closing_mm", p.closing_mm, Range::non_negative(),
                          "each label closed by this (mm) and filled before its surface is taken, as the surface drive's targets are");
  p.max_points = r.integer("max_points", p.max_points, 100, 10000000, "surface points per side and label (a regular subsample beyond)");
  p.iterations = r.integer("iterations", p.iterations, 1, 10000, "Levenberg-Marquardt iterations per stage, at most");
  return p;
}

std::vector<LabelAlignment> align_labels(const LabelVolume& start, const LabelVolume& end, const std::vector<std::uint8_t>& labels,
                                         const AlignParams& p, const std::function<void(const std::string&)>& info) {
  std::vector<LabelAlignment> out;
  for (auto l : labels) {
    const bool in_start = std::find(start.data.begin(), start.data.end(), l) != start.data.end();
    const bool in_end = std::find(end.data.begin(), end.data.end(), l) != end.data.end();
    if (!in_start || !in_end) {
      if (in_start || in_end)
        info("align: label " + std::to_string(l) + " is in the " + (in_start ? "start" : "end") + " map only: not aligned");
      continue;
    }
    const Side s = make_side(start, l, p), e = make_side(end, l, p);
    LabelAlignment la;
    la.label = l;
    la.start_ml = s.ml;
    la.end_ml = e.ml;
    la.start_centroid = from_eigen(s.centroid);
    la.end_centroid = from_eigen(e.centroid);
    la.start_points = s.pts.p.size();
    la.end_points = e.pts.p.size();
    const std::string& last = l == 4 ? p.tumor_model : p.model;
    Map m;
    m.c = s.centroid;
    Problem pb{s, e, p, Model::rigid};
    la.dice_before = mapped_dice(s, e, m);
    // The translation: fitted from no motion and from the centroids' shift (a scan that cuts the
    // lungs differently biases the centroids), the better kept.
    pb.model = Model::translation;
    long titer = 0;
    {
      Map from_centroids = m;
      from_centroids.t = e.centroid - s.centroid;
      const Fit a = fit(pb, m), b = fit(pb, from_centroids);
      const bool take_b = total_cost(pb, b.map) <= total_cost(pb, a.map);
      m = take_b ? b.map : a.map;
      titer = take_b ? b.iterations : a.iterations;
    }
    auto record = [&](const std::string& name, const Map& mm, long iters) {
      AlignStage st;
      st.name = name;
      st.map = to_affine(mm);
      st.iterations = iters;
      mismatch(pb, mm, st);
      st.dice = mapped_dice(s, e, mm);
      info("align: label " + std::to_string(l) + " " + name + ": surface mismatch rms " + std::to_string(st.rms_mm) + " mm (" +
           std::to_string(int(std::lround(100 * st.inlier_fraction))) + " % within 3 sigma), Dice " + std::to_string(st.dice) +
           (iters ? ", " + std::to_string(iters) + " iterations" : ""));
      la.stages.push_back(st);
    };
    record("translation", m, titer);
    if (last != "translation") {
      pb.model = Model::rigid;
      const Fit fr = fit(pb, m);
      m = fr.map;
      record("rigid", m, fr.iterations);
      if (last == "affine") {
        pb.model = Model::affine;
        const Fit fa = fit(pb, m);
        m = fa.map;
        record("affine", m, fa.iterations);
      }
    }
    out.push_back(std::move(la));
  }
  if (out.empty()) throw InputError("align: the start and end label maps share none of the labels to align");
  return out;
}

}  // namespace lungmps::seg
