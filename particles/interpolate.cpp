#include "particles/interpolate.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>

namespace lungmps {

DisplacementField::DisplacementField(const ParticleSet& ref, std::vector<double> u_mm) : ps_(ref), u_(std::move(u_mm)) {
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
  for (int a = 0; a < 3; ++a) dims_[a] = std::max(1L, long((hi[std::size_t(a)] - lo_[std::size_t(a)]) / cell_) + 1);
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
  order_.resize(ref.size());
  std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
  for (std::size_t i = 0; i < ref.size(); ++i) order_[fill[cid[i]]++] = std::uint32_t(i);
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
        for (auto q = start_[k]; q < start_[k + 1]; ++q) {
          const std::size_t i = order_[q];
          const double ex = ps_.x[i] - p[0], ey = ps_.y[i] - p[1], ez = ps_.z[i] - p[2];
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

}  // namespace lungmps
