#pragma once
// The alignment's fit (align.hpp): the pleural masks and their distance maps, the surface points of
// both sides, the robust residuals and their Jacobians, Levenberg-Marquardt. Internal to
// segmentation/align*.cpp.
#include <Eigen/Dense>
#include <cstdint>
#include <vector>

#include "segmentation/align.hpp"

namespace lungmps::seg::align_fit {

using M3 = Eigen::Matrix3d;
using V3 = Eigen::Vector3d;

inline M3 to_eigen(const Mat3d& a) {
  M3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a[std::size_t(3 * r + c)];
  return m;
}
inline Mat3d from_eigen(const M3& m) {
  Mat3d a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a[std::size_t(3 * r + c)] = m(r, c);
  return a;
}
inline V3 to_eigen(const Vec3d& v) { return V3(v[0], v[1], v[2]); }
inline Vec3d from_eigen(const V3& v) { return {v[0], v[1], v[2]}; }

// Rodrigues: exp([w]x).
inline M3 rotation_of(const V3& w) {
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

// The pleural mask of label l of v (closed by closing_mm and filled), its distance map on a box of
// the image, its surface points (a regular subsample of max_points), its volume and centroid.
Side make_side(const LabelVolume& v, std::uint8_t l, const AlignParams& p);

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

inline double cauchy_rho(double r, double s) { return 0.5 * s * s * std::log1p((r / s) * (r / s)); }
inline double cauchy_w(double r, double s) { return 1.0 / (1.0 + (r / s) * (r / s)); }

// The robust cost of a map over a fixed set of points (a point left out under this map costs as
// a residual of 3 sigma, so that the fit gains nothing by moving points off a surface).
// The robust cost over every surface point of both sides.
double total_cost(const Problem& pb, const Map& m);

struct Fit {
  Map map;
  long iterations = 0;
};
// Levenberg-Marquardt from m over pb's parameters (iteratively reweighted Cauchy weights).
Fit fit(const Problem& pb, Map m);
// The surface mismatch of a map over both sides, into st (rms within 3 sigma, mean |.|, inliers).
void mismatch(const Problem& pb, const Map& m, AlignStage& st);
// Dice of the start mask mapped by m against the end mask.
double mapped_dice(const Side& start, const Side& end, const Map& m);
AffineMap to_affine(const Map& m);

}  // namespace lungmps::seg::align_fit
