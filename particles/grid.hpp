#pragma once
// A regular image grid in the patient (LPS) frame, millimetres, with the same conventions as ITK:
//   x_phys = origin + D * diag(spacing) * index
// where D (direction) is a 3x3 matrix whose columns are the image axes in patient coordinates.
// Volume<T> is a plain voxel buffer on such a grid (x fastest, then y, then z, as ITK stores it).
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace lungmps {

using Vec3d = std::array<double, 3>;
using Mat3d = std::array<double, 9>;  // row-major

struct ImageGrid {
  std::array<std::size_t, 3> size{0, 0, 0};
  Vec3d spacing{1, 1, 1};  // mm
  Vec3d origin{0, 0, 0};   // mm, centre of voxel (0,0,0)
  Mat3d direction{1, 0, 0, 0, 1, 0, 0, 0, 1};

  std::size_t voxel_count() const { return size[0] * size[1] * size[2]; }
  double voxel_volume_mm3() const { return spacing[0] * spacing[1] * spacing[2]; }
  std::size_t linear(std::size_t i, std::size_t j, std::size_t k) const { return i + size[0] * (j + size[1] * k); }
  bool inside(long i, long j, long k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < long(size[0]) && j < long(size[1]) && k < long(size[2]);
  }
  // Continuous index -> physical point (mm).
  Vec3d to_physical(double i, double j, double k) const {
    const double a = i * spacing[0], b = j * spacing[1], c = k * spacing[2];
    return {origin[0] + direction[0] * a + direction[1] * b + direction[2] * c,
            origin[1] + direction[3] * a + direction[4] * b + direction[5] * c,
            origin[2] + direction[6] * a + direction[7] * b + direction[8] * c};
  }
  // Physical point (mm) -> continuous index. Uses D^T, exact for orthonormal directions
  // (ITK images read from NIfTI, MetaImage, NRRD and DICOM always have them).
  Vec3d to_index(const Vec3d& p) const {
    const double d0 = p[0] - origin[0], d1 = p[1] - origin[1], d2 = p[2] - origin[2];
    return {(direction[0] * d0 + direction[3] * d1 + direction[6] * d2) / spacing[0],
            (direction[1] * d0 + direction[4] * d1 + direction[7] * d2) / spacing[1],
            (direction[2] * d0 + direction[5] * d1 + direction[8] * d2) / spacing[2]};
  }
  // The voxel nearest to the physical point p (mm): its linear index in *lin; false outside the grid.
  bool nearest_voxel(const Vec3d& p, std::size_t* lin) const {
    const auto idx = to_index(p);
    const long i = std::lround(idx[0]), j = std::lround(idx[1]), k = std::lround(idx[2]);
    if (!inside(i, j, k)) return false;
    *lin = linear(std::size_t(i), std::size_t(j), std::size_t(k));
    return true;
  }
  // Which image axis (0,1,2) runs closest to the patient axis `patient_axis` (0 L, 1 P, 2 S),
  // and with which sign (+1: index grows towards +patient axis).
  int image_axis_for(int patient_axis, int* sign = nullptr) const {
    int best = 0;
    double bestv = 0;
    for (int c = 0; c < 3; ++c) {
      const double v = direction[patient_axis * 3 + c];
      if (std::fabs(v) > std::fabs(bestv)) {
        bestv = v;
        best = c;
      }
    }
    if (sign) *sign = bestv >= 0 ? 1 : -1;
    return best;
  }
  bool same_geometry(const ImageGrid& o, double tol = 1e-4) const {
    if (size != o.size) return false;
    for (int a = 0; a < 3; ++a)
      if (std::fabs(spacing[a] - o.spacing[a]) > tol || std::fabs(origin[a] - o.origin[a]) > tol * 10) return false;
    for (int a = 0; a < 9; ++a)
      if (std::fabs(direction[a] - o.direction[a]) > tol) return false;
    return true;
  }
};

template <typename T>
struct Volume {
  ImageGrid grid;
  std::vector<T> data;

  Volume() = default;
  explicit Volume(const ImageGrid& g, T fill = T{}) : grid(g), data(g.voxel_count(), fill) {}
  T& at(std::size_t i, std::size_t j, std::size_t k) { return data[grid.linear(i, j, k)]; }
  const T& at(std::size_t i, std::size_t j, std::size_t k) const { return data[grid.linear(i, j, k)]; }
};

// Derivative of v along each image axis at voxel (i, j, k), per mm of that axis: central where both
// neighbours exist, one-sided at the border, 0 across an axis of one voxel.
inline void central_difference(const Volume<float>& v, long i, long j, long k, double* di) {
  const auto& g = v.grid;
  const long c[3] = {i, j, k}, n[3] = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
  for (int a = 0; a < 3; ++a) {
    long lo[3] = {i, j, k}, hi[3] = {i, j, k};
    lo[a] = c[a] > 0 ? c[a] - 1 : 0;
    hi[a] = c[a] + 1 < n[a] ? c[a] + 1 : n[a] - 1;
    const double span = double(hi[a] - lo[a]) * g.spacing[std::size_t(a)];
    di[a] = span > 0 ? (double(v.at(std::size_t(hi[0]), std::size_t(hi[1]), std::size_t(hi[2]))) -
                        double(v.at(std::size_t(lo[0]), std::size_t(lo[1]), std::size_t(lo[2])))) /
                           span
                     : 0.0;
  }
}

using LabelVolume = Volume<std::uint8_t>;
using CtVolume = Volume<std::int16_t>;
// Three components per voxel (a displacement field: mm, patient frame).
using VectorVolume = Volume<std::array<float, 3>>;

}  // namespace lungmps
