// Global alignment of label surfaces (align.hpp): the pleural masks, their distance maps, the
// surface points of both sides, and the translation -> rigid -> affine fits.
#include "segmentation/align.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>

#include "particles/error.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps::seg {

namespace {

using M3 = Eigen::Matrix3d;
using V3 = Eigen::Vector3d;

M3 to_eigen(const Mat3d& a) {
  M3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a[std::size_t(3 * r + c)];
  return m;
}
Mat3d from_eigen(const M3& m) {
  Mat3d a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a[std::size_t(3 * r + c)] = m(r, c);
  return a;
}
V3 to_eigen(const Vec3d& v) { return V3(v[0], v[1], v[2]); }
Vec3d from_eigen(const V3& v) { return {v[0], v[1], v[2]}; }

// Rodrigues: exp([w]x).
M3 rotation_of(const V3& w) {
  const double th = w.norm();
  if (th < 1e-12) return M3::Identity();
  return Eigen::AngleAxisd(th, w / th).toRotationMatrix();
}

// A label's signed distance (mm) to its pleural surface on a box of its image, with the box faces
// that are the image's own edges (an open face of a cut scan lies there).
struct DistanceMap {
  ImageGrid grid;
  std::vector<float> d;
  bool open[3][2] = {{false, false}, {false, false}, {false, false}};  // [axis][low, high]: the box face is the image's edge
  M3 index_to_phys_grad;                                               // D diag(1/spacing): index-space gradient -> physical gradient

  // Trilinear value and its exact gradient (per mm, patient frame). False outside the box or
  // within `border_mm` of an open face.
  bool sample(const V3& p, double border_mm, double& v, V3& g) const {
    const auto ci = grid.to_index({p[0], p[1], p[2]});
    double f[3];
    long i0[3];
    for (int a = 0; a < 3; ++a) {
      const double n = double(grid.size[std::size_t(a)]);
      if (!(ci[std::size_t(a)] >= 0 && ci[std::size_t(a)] <= n - 1)) return false;
      const double b = border_mm / grid.spacing[std::size_t(a)];
      if (open[a][0] && ci[std::size_t(a)] < b) return false;
      if (open[a][1] && ci[std::size_t(a)] > n - 1 - b) return false;
      i0[a] = std::min(long(std::floor(ci[std::size_t(a)])), long(n) - 2);
      if (i0[a] < 0) i0[a] = 0;
      f[a] = ci[std::size_t(a)] - double(i0[a]);
      if (grid.size[std::size_t(a)] == 1) return false;
    }
    double c[2][2][2];
    for (int dz = 0; dz < 2; ++dz)
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx)
          c[dz][dy][dx] = d[grid.linear(std::size_t(i0[0] + dx), std::size_t(i0[1] + dy), std::size_t(i0[2] + dz))];
    const double fx = f[0], fy = f[1], fz = f[2];
    auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
    const double c00 = lerp(c[0][0][0], c[0][0][1], fx), c01 = lerp(c[0][1][0], c[0][1][1], fx);
    const double c10 = lerp(c[1][0][0], c[1][0][1], fx), c11 = lerp(c[1][1][0], c[1][1][1], fx);
    const double c0 = lerp(c00, c01, fy), c1 = lerp(c10, c11, fy);
    v = lerp(c0, c1, fz);
    V3 gi;
    gi[2] = c1 - c0;
    gi[1] = lerp(c01 - c00, c11 - c10, fz);
    const double d00 = c[0][0][1] - c[0][0][0], d01 = c[0][1][1] - c[0][1][0];
    const double d10 = c[1][0][1] - c[1][0][0], d11 = c[1][1][1] - c[1][1][0];
    gi[0] = lerp(lerp(d00, d01, fy), lerp(d10, d11, fy), fz);
    g = index_to_phys_grad * gi;
    return true;
  }
};

// One side of the fit: the surface points of a mask (voxel centres on both sides of its faces)
// with their own distance values.
struct SurfacePoints {
  std::vector<V3> p;
  std::vector<double> d;
};

struct Side {
  LabelVolume mask;  // the pleural mask on its box
  DistanceMap dist;
  SurfacePoints pts;
  double ml = 0;
  V3 centroid = V3::Zero();
};

Side make_side(const LabelVolume& v, std::uint8_t l, const AlignParams& p) {
  Side s;
  std::array<long, 3> margin;
  for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = long(std::ceil((40.0 + p.closing_mm) / v.grid.spacing[std::size_t(a)]));
  LabelVolume sel = select_label(v, l);
  const Box b = bounding_box(sel, margin);
  s.mask = fill_holes(closing(crop(sel, b), p.closing_mm));
  const auto& g = s.mask.grid;
  s.dist.grid = g;
  s.dist.d = surface_signed_distance_mm(s.mask).data;
  for (int a = 0; a < 3; ++a) {
    s.dist.open[a][0] = b.lo[std::size_t(a)] == 0;
    s.dist.open[a][1] = b.hi[std::size_t(a)] == long(v.grid.size[std::size_t(a)]);
  }
  const M3 D = to_eigen(g.direction);
  s.dist.index_to_phys_grad = D * V3(1 / g.spacing[0], 1 / g.spacing[1], 1 / g.spacing[2]).asDiagonal();
  // Volume and centroid of the label's own voxels (not the closed mask).
  double n = 0;
  V3 c = V3::Zero();
  for (std::size_t k = 0; k < v.grid.size[2]; ++k)
    for (std::size_t j = 0; j < v.grid.size[1]; ++j)
      for (std::size_t i = 0; i < v.grid.size[0]; ++i)
        if (v.at(i, j, k) == l) {
          c += to_eigen(v.grid.to_physical(double(i), double(j), double(k)));
          n += 1;
        }
  s.ml = n * v.grid.voxel_volume_mm3() / 1000;
  s.centroid = n > 0 ? V3(c / n) : V3::Zero();
  // The surface shells: voxels with a face neighbour on the other side of the mask.
  const long nx = long(g.size[0]), ny = long(g.size[1]), nz = long(g.size[2]);
  std::vector<std::size_t> shell;
  for (long k = 0; k < nz; ++k)
    for (long j = 0; j < ny; ++j)
      for (long i = 0; i < nx; ++i) {
        const auto here = s.mask.at(std::size_t(i), std::size_t(j), std::size_t(k));
        const long nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
        bool edge = false;
        for (const auto& q : nb)
          if (g.inside(q[0], q[1], q[2]) && s.mask.at(std::size_t(q[0]), std::size_t(q[1]), std::size_t(q[2])) != here) edge = true;
        if (edge) shell.push_back(g.linear(std::size_t(i), std::size_t(j), std::size_t(k)));
      }
  const std::size_t stride = std::max<std::size_t>(1, (shell.size() + std::size_t(p.max_points) - 1) / std::size_t(p.max_points));
  for (std::size_t q = 0; q < shell.size(); q += stride) {
    const std::size_t lin = shell[q];
    const std::size_t i = lin % g.size[0], j = (lin / g.size[0]) % g.size[1], k = lin / (g.size[0] * g.size[1]);
    s.pts.p.push_back(to_eigen(g.to_physical(double(i), double(j), double(k))));
    s.pts.d.push_back(s.dist.d[lin]);
  }
  return s;
}

// The current map as (A, t) about the start centroid c: y = A (x - c) + c + t.
struct Map {
  M3 A = M3::Identity();
  V3 t = V3::Zero();
  V3 c = V3::Zero();
  V3 apply(const V3& x) const { return A * (x - c) + c + t; }
  V3 inverse(const V3& y) const { return A.lu().solve(y - c - t) + c; }
};

enum class Model { translation, rigid, affine };

// The residuals, their Jacobians and weights at a map, over both sides.
struct Problem {
  const Side& start;
  const Side& end;
  const AlignParams& p;
  Model model;

  int nparams() const { return model == Model::translation ? 3 : model == Model::rigid ? 6 : 12; }

  // Residual of start point q under m (forward) or of end point q (backward), with its
  // Jacobian row (size nparams) when J is given. False where the point is left out.
  bool forward(const Map& m, std::size_t q, double& r, double* J) const {
    const V3& x = start.pts.p[q];
    const V3 y = m.apply(x);
    double v;
    V3 g;
    if (!end.dist.sample(y, p.border_mm, v, g)) return false;
    r = v - start.pts.d[q];
    if (J) {
      const V3 dx = x - m.c;
      if (model == Model::translation) {
        for (int a = 0; a < 3; ++a) J[a] = g[a];
      } else if (model == Model::rigid) {
        const V3 w = (m.A * dx).cross(g);  // d r / d omega for A <- exp([omega]x) A
        for (int a = 0; a < 3; ++a) J[a] = w[a], J[3 + a] = g[a];
      } else {
        for (int rr = 0; rr < 3; ++rr)
          for (int cc = 0; cc < 3; ++cc) J[3 * rr + cc] = g[rr] * dx[cc];
        for (int a = 0; a < 3; ++a) J[9 + a] = g[a];
      }
    }
    return true;
  }
  bool backward(const Map& m, const M3& Ainv, std::size_t q, double& r, double* J) const {
    const V3& y = end.pts.p[q];
    const V3 z = Ainv * (y - m.c - m.t) + m.c;
    double v;
    V3 g;
    if (!start.dist.sample(z, p.border_mm, v, g)) return false;
    r = v - end.pts.d[q];
    if (J) {
      // z = A^-1 (y - c - t) + c: dz = -A^-1 (dA (z - c) + dt); h = A^-T g.
      const V3 h = Ainv.transpose() * g;
      const V3 dz = z - m.c;
      if (model == Model::translation) {
        for (int a = 0; a < 3; ++a) J[a] = -h[a];
      } else if (model == Model::rigid) {
        const V3 w = y - m.c - m.t;  // dA (z - c) = omega x (A (z - c)) = omega x w
        const V3 jw = -w.cross(h);
        for (int a = 0; a < 3; ++a) J[a] = jw[a], J[3 + a] = -h[a];
      } else {
        for (int rr = 0; rr < 3; ++rr)
          for (int cc = 0; cc < 3; ++cc) J[3 * rr + cc] = -h[rr] * dz[cc];
        for (int a = 0; a < 3; ++a) J[9 + a] = -h[a];
      }
    }
    return true;
  }
};

double cauchy_rho(double r, double s) { return 0.5 * s * s * std::log1p((r / s) * (r / s)); }
double cauchy_w(double r, double s) { return 1.0 / (1.0 + (r / s) * (r / s)); }

// The robust cost of a map over a fixed set of points (a point left out under this map costs as
// a residual of 3 sigma, so that the fit gains nothing by moving points off a surface).
double cost(const Problem& pb, const Map& m, const std::vector<std::size_t>& fw, const std::vector<std::size_t>& bw) {
  const double s = pb.p.robust_mm, out = cauchy_rho(3 * s, s);
  const M3 Ainv = m.A.inverse();
  double e = 0;
  for (auto q : fw) {
    double r;
    e += pb.forward(m, q, r, nullptr) ? cauchy_rho(r, s) : out;
  }
  for (auto q : bw) {
    double r;
    e += pb.backward(m, Ainv, q, r, nullptr) ? cauchy_rho(r, s) : out;
  }
  return e;
}

// The robust cost over every surface point of both sides.
double total_cost(const Problem& pb, const Map& m) {
  std::vector<std::size_t> fw(pb.start.pts.p.size()), bw(pb.end.pts.p.size());
  for (std::size_t q = 0; q < fw.size(); ++q) fw[q] = q;
  for (std::size_t q = 0; q < bw.size(); ++q) bw[q] = q;
  return cost(pb, m, fw, bw);
}

struct Fit {
  Map map;
  long iterations = 0;
};

Fit fit(const Problem& pb, Map m) {
  const int np = pb.nparams();
  const double s = pb.p.robust_mm;
  double lambda = -1;
  long it = 0;
  for (; it < pb.p.iterations; ++it) {
    // The points that take part at the current map, their weights, the normal equations.
    std::vector<std::size_t> fw, bw;
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(np, np);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(np);
    const M3 Ainv = m.A.inverse();
    std::vector<double> J(static_cast<std::size_t>(np), 0.0);
    auto add = [&](double r) {
      const double w = cauchy_w(r, s);
      const Eigen::Map<const Eigen::VectorXd> j(J.data(), np);
      H.noalias() += w * j * j.transpose();
      grad.noalias() += w * r * j;
    };
    for (std::size_t q = 0; q < pb.start.pts.p.size(); ++q) {
      double r;
      if (pb.forward(m, q, r, J.data())) fw.push_back(q), add(r);
    }
    for (std::size_t q = 0; q < pb.end.pts.p.size(); ++q) {
      double r;
      if (pb.backward(m, Ainv, q, r, J.data())) bw.push_back(q), add(r);
    }
    if (fw.size() + bw.size() < std::size_t(4 * np)) break;
    const double e0 = cost(pb, m, fw, bw);
    if (lambda < 0) lambda = 1e-3;  // Marquardt: relative to each diagonal entry
    bool accepted = false;
    Map trial;
    for (int tries = 0; tries < 12 && !accepted; ++tries) {
      Eigen::MatrixXd Hd = H;
      for (int a = 0; a < np; ++a) Hd(a, a) += lambda * std::max(H(a, a), 1e-12);
      const Eigen::VectorXd delta = -Hd.ldlt().solve(grad);
      trial = m;
      if (pb.model == Model::translation) {
        trial.t = m.t + V3(delta[0], delta[1], delta[2]);
      } else if (pb.model == Model::rigid) {
        trial.A = rotation_of(V3(delta[0], delta[1], delta[2])) * m.A;
        trial.t = m.t + V3(delta[3], delta[4], delta[5]);
      } else {
        for (int rr = 0; rr < 3; ++rr)
          for (int cc = 0; cc < 3; ++cc) trial.A(rr, cc) += delta[3 * rr + cc];
        trial.t += V3(delta[9], delta[10], delta[11]);
      }
      if (!(trial.A.determinant() > 0.05)) {
        lambda *= 4;
        continue;
      }
      const double e1 = cost(pb, trial, fw, bw);
      if (e1 < e0) {
        accepted = true;
        lambda = std::max(lambda / 3, 1e-12);
        const double change = (trial.A - m.A).cwiseAbs().maxCoeff() * 100 + (trial.t - m.t).cwiseAbs().maxCoeff();
        m = trial;
        if (change < 1e-4 || (e0 - e1) < 1e-9 * e0) return {m, it + 1};
      } else {
        lambda *= 4;
      }
    }
    if (!accepted) break;
  }
  return {m, it};
}

// Surface mismatch of a map over both sides (every point used; rms over those within 3 sigma).
void mismatch(const Problem& pb, const Map& m, AlignStage& st) {
  const M3 Ainv = m.A.inverse();
  double sum2 = 0, sum_abs = 0;
  std::size_t n = 0, inl = 0;
  auto take = [&](double r) {
    sum_abs += std::fabs(r);
    ++n;
    if (std::fabs(r) <= 3 * pb.p.robust_mm) sum2 += r * r, ++inl;
  };
  for (std::size_t q = 0; q < pb.start.pts.p.size(); ++q) {
    double r;
    if (pb.forward(m, q, r, nullptr)) take(r);
  }
  for (std::size_t q = 0; q < pb.end.pts.p.size(); ++q) {
    double r;
    if (pb.backward(m, Ainv, q, r, nullptr)) take(r);
  }
  st.rms_mm = inl ? std::sqrt(sum2 / double(inl)) : 0;
  st.mean_abs_mm = n ? sum_abs / double(n) : 0;
  st.inlier_fraction = n ? double(inl) / double(n) : 0;
}

// Dice of the start mask mapped by m against the end mask (every second voxel of the end box
// along each axis; the mapped start volume is det A times the start's).
double mapped_dice(const Side& start, const Side& end, const Map& m) {
  const M3 Ainv = m.A.inverse();
  const auto& g = end.mask.grid;
  double both = 0, in_end = 0, start_n = 0;
  for (auto v : start.mask.data) start_n += v != 0;
  const double start_mm3 = start_n * start.mask.grid.voxel_volume_mm3() * m.A.determinant();
  for (std::size_t k = 0; k < g.size[2]; k += 2)
    for (std::size_t j = 0; j < g.size[1]; j += 2)
      for (std::size_t i = 0; i < g.size[0]; i += 2) {
        if (!end.mask.at(i, j, k)) continue;
        in_end += 1;
        const V3 z = Ainv * (to_eigen(g.to_physical(double(i), double(j), double(k))) - m.c - m.t) + m.c;
        std::size_t lin;
        if (start.mask.grid.nearest_voxel({z[0], z[1], z[2]}, &lin) && start.mask.data[lin]) both += 1;
      }
  const double cell = 8 * g.voxel_volume_mm3();
  const double end_mm3 =
      double(std::count_if(end.mask.data.begin(), end.mask.data.end(), [](std::uint8_t v) { return v != 0; })) * g.voxel_volume_mm3();
  (void)in_end;
  return 2 * both * cell / std::max(start_mm3 + end_mm3, 1e-9);
}

AffineMap to_affine(const Map& m) {
  AffineMap a;
  a.A = from_eigen(m.A);
  a.t = from_eigen(m.t);
  a.centre = from_eigen(m.c);
  return a;
}

}  // namespace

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
