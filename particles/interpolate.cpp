#include "particles/interpolate.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "particles/error.hpp"

namespace lungmps {

DisplacementField::DisplacementField(const ParticleSet& ref, std::vector<double> u_mm) {
  if (u_mm.size() != 3 * ref.size())
    throw InputError("displacement field: " + std::to_string(u_mm.size()) + " numbers for " + std::to_string(ref.size()) +
                     " particles (3 each expected)");
  r_ = 2.0 * ref.spacing_mm;
  cell_ = r_;
  lo_ = {1e300, 1e300, 1e300};
  Vec3d hi{-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const double p[3] = {ref.x[i], ref.y[i], ref.z[i]};
    for (int a = 0; a < 3; ++a) {
      lo_[std::size_t(a)] = std::min(lo_[std::size_t(a)], p[a]);
      hi[std::size_t(a)] = std::max(hi[std::size_t(a)], p[a]);
    }
  }
  // A sparse set (a few particles far apart) would ask for a cell grid far larger than itself:
  // coarser cells then, until the grid holds at most 8 cells a particle (a lattice set has about
  // 1/8 of a cell a particle, so this never changes the cells of a real one).
  auto cells = [&](double c) {
    double n = 1;
    for (int a = 0; a < 3; ++a) n *= std::floor((hi[std::size_t(a)] - lo_[std::size_t(a)]) / c) + 1;
    return n;
  };
  if (ref.size() > 0)
    while (cells(cell_) > 8.0 * double(ref.size()) + 64) cell_ *= 2;
  for (int a = 0; a < 3; ++a) dims_[a] = ref.size() ? std::max(1L, long((hi[std::size_t(a)] - lo_[std::size_t(a)]) / cell_) + 1) : 1;
  const std::size_t nc = std::size_t(dims_[0] * dims_[1] * dims_[2]);
  start_.assign(nc + 1, 0);
  std::vector<std::uint32_t> cid(ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    long c[3];
    const double p[3] = {ref.x[i], ref.y[i], ref.z[i]};
    for (int a = 0; a < 3; ++a) c[a] = std::min(dims_[a] - 1, long((p[a] - lo_[std::size_t(a)]) / cell_));
    cid[i] = std::uint32_t(c[0] + dims_[0] * (c[1] + dims_[1] * c[2]));
    ++start_[cid[i] + 1];
  }
  std::partial_sum(start_.begin(), start_.end(), start_.begin());
  std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
  x_.resize(ref.size());
  y_.resize(ref.size());
  z_.resize(ref.size());
  u_.resize(3 * ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const std::size_t q = fill[cid[i]]++;
    x_[q] = ref.x[i];
    y_[q] = ref.y[i];
    z_[q] = ref.z[i];
    for (std::size_t a = 0; a < 3; ++a) u_[3 * q + a] = u_mm[3 * i + a];
  }
}

bool DisplacementField::at(const Vec3d& p, Vec3d* u) const {
  long c[3];
  for (int a = 0; a < 3; ++a) c[a] = long(std::floor((p[std::size_t(a)] - lo_[std::size_t(a)]) / cell_));
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  Eigen::Matrix<double, 4, 3> B = Eigen::Matrix<double, 4, 3>::Zero();
  int count = 0;
  double wsum = 0;
  Eigen::Vector3d uw = Eigen::Vector3d::Zero();
  for (long dz = -1; dz <= 1; ++dz)
    for (long dy = -1; dy <= 1; ++dy)
      for (long dx = -1; dx <= 1; ++dx) {
        const long a = c[0] + dx, b = c[1] + dy, d = c[2] + dz;
        if (a < 0 || b < 0 || d < 0 || a >= dims_[0] || b >= dims_[1] || d >= dims_[2]) continue;
        const std::size_t k = std::size_t(a + dims_[0] * (b + dims_[1] * d));
        for (std::size_t i = start_[k]; i < start_[k + 1]; ++i) {
          const double ex = x_[i] - p[0], ey = y_[i] - p[1], ez = z_[i] - p[2];
          const double d2 = (ex * ex + ey * ey + ez * ez) / (r_ * r_);
          if (d2 >= 1) continue;
          const double w = (1 - d2) * (1 - d2);
          const Eigen::Vector4d basis(1, ex / r_, ey / r_, ez / r_);
          const Eigen::Vector3d ui(u_[3 * i], u_[3 * i + 1], u_[3 * i + 2]);
          A += w * basis * basis.transpose();
          B += w * basis * ui.transpose();
          uw += w * ui;
          wsum += w;
          ++count;
        }
      }
  if (count == 0) return false;
  if (count >= 4) {
    // A is symmetric positive semi-definite: Cholesky where it is well conditioned (nearly always:
    // the particles around a point span 3-D), the rank-revealing LU where it is not.
    const Eigen::LLT<Eigen::Matrix4d> llt(A);
    const auto& L = llt.matrixLLT();
    const double dmin = std::min({L(0, 0), L(1, 1), L(2, 2), L(3, 3)}), dmax = std::max({L(0, 0), L(1, 1), L(2, 2), L(3, 3)});
    if (llt.info() == Eigen::Success && dmin > 1e-6 * dmax) {
      const Eigen::Matrix<double, 4, 3> coef = llt.solve(B);
      *u = {coef(0, 0), coef(0, 1), coef(0, 2)};
      return true;
    }
    Eigen::FullPivLU<Eigen::Matrix4d> lu(A);
    if (lu.rank() == 4) {
      const Eigen::Matrix<double, 4, 3> coef = lu.solve(B);
      *u = {coef(0, 0), coef(0, 1), coef(0, 2)};
      return true;
    }
  }
  *u = {uw[0] / wsum, uw[1] / wsum, uw[2] / wsum};  // too few neighbours for a linear fit
  return true;
}

bool DisplacementField::extrapolate(const Vec3d& p, double max_mm, Vec3d* u, double* nearest_mm) const {
  long c[3];
  for (int a = 0; a < 3; ++a) c[a] = long(std::floor((p[std::size_t(a)] - lo_[std::size_t(a)]) / cell_));
  // Every particle of the cells within `reach` cells of p's (p may lie outside the cell grid).
  auto visit = [&](long reach, auto&& f) {
    for (long dz = -reach; dz <= reach; ++dz)
      for (long dy = -reach; dy <= reach; ++dy)
        for (long dx = -reach; dx <= reach; ++dx) {
          const long a = c[0] + dx, b = c[1] + dy, d = c[2] + dz;
          if (a < 0 || b < 0 || d < 0 || a >= dims_[0] || b >= dims_[1] || d >= dims_[2]) continue;
          const std::size_t k = std::size_t(a + dims_[0] * (b + dims_[1] * d));
          for (std::size_t i = start_[k]; i < start_[k + 1]; ++i) f(i);
        }
  };
  auto dist2 = [&](std::size_t i) {
    const double ex = x_[i] - p[0], ey = y_[i] - p[1], ez = z_[i] - p[2];
    return ex * ex + ey * ey + ez * ez;
  };
  // The nearest particle: grow the search until a particle is found, then once more (a particle
  // in the next shell of cells may be nearer than the first one found).
  const long max_reach = long(std::ceil(max_mm / cell_)) + 1;
  double best2 = 1e300;
  for (long reach = 1; reach <= max_reach && best2 == 1e300; ++reach)
    visit(reach, [&](std::size_t i) { best2 = std::min(best2, dist2(i)); });
  if (best2 == 1e300) return false;
  const double dmin = std::sqrt(best2);
  if (dmin > max_mm) return false;
  const double R = dmin + r_;
  double wsum = 0;
  Vec3d acc{0, 0, 0};
  visit(long(std::ceil(R / cell_)) + 1, [&](std::size_t i) {
    const double d2 = dist2(i) / (R * R);
    if (d2 >= 1) return;
    const double w = (1 - d2) * (1 - d2);
    for (int a = 0; a < 3; ++a) acc[std::size_t(a)] += w * u_[3 * i + std::size_t(a)];
    wsum += w;
  });
  if (!(wsum > 0)) return false;
  *u = {acc[0] / wsum, acc[1] / wsum, acc[2] / wsum};
  if (nearest_mm) *nearest_mm = dmin;
  return true;
}

}  // namespace lungmps
