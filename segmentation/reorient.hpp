#pragma once
// Images for viewers that ignore an image's direction (ParaView's MetaImage reader): the same voxels
// on a grid of identity direction, so that they lie where the particles and surfaces lie.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "particles/grid.hpp"

namespace lungmps::seg {

// A MetaImage file name (.mha): the copy written for ParaView.
inline bool is_metaimage(const std::string& path) { return path.size() > 4 && path.compare(path.size() - 4, 4, ".mha") == 0; }

// Which image axis runs along patient axis a (perm[a]) and in which sense (sign[a] = +-1), when the
// direction is a signed permutation (every column a patient axis, up to 1e-6); false for an oblique one.
inline bool signed_permutation(const ImageGrid& g, std::array<int, 3>& perm, std::array<int, 3>& sign) {
  for (int a = 0; a < 3; ++a) {
    int found = -1;
    for (int c = 0; c < 3; ++c) {
      const double v = g.direction[std::size_t(3 * a + c)];
      if (std::fabs(std::fabs(v) - 1) < 1e-6) {
        if (found >= 0) return false;
        found = c;
        sign[std::size_t(a)] = v > 0 ? 1 : -1;
      } else if (std::fabs(v) > 1e-6) {
        return false;
      }
    }
    if (found < 0) return false;
    perm[std::size_t(a)] = found;
  }
  return perm[0] != perm[1] && perm[1] != perm[2] && perm[0] != perm[2];
}

// The volume on a grid of identity direction: for a signed-permutation direction (an axis-aligned
// scan, DIR-Lab's reversed z, a feet-first series) the array permuted and flipped, voxel for voxel
// (the same physical voxel centres); for an oblique one resampled by the nearest voxel onto an
// identity grid of the finest spacing over the volume's box (`outside` where it has none).
template <typename T>
Volume<T> identity_direction(const Volume<T>& v, T outside = T{}) {
  const ImageGrid& g = v.grid;
  std::array<int, 3> perm{}, sign{};
  ImageGrid o;
  o.direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  if (signed_permutation(g, perm, sign)) {
    std::array<double, 3> first{};
    for (int a = 0; a < 3; ++a) {
      const int c = perm[std::size_t(a)];
      o.size[std::size_t(a)] = g.size[std::size_t(c)];
      o.spacing[std::size_t(a)] = g.spacing[std::size_t(c)];
      first[std::size_t(c)] = sign[std::size_t(a)] > 0 ? 0.0 : double(g.size[std::size_t(c)] - 1);
    }
    o.origin = g.to_physical(first[0], first[1], first[2]);
    Volume<T> out(o);
    for (std::size_t k = 0; k < o.size[2]; ++k)
      for (std::size_t j = 0; j < o.size[1]; ++j)
        for (std::size_t i = 0; i < o.size[0]; ++i) {
          const std::size_t n[3] = {i, j, k};
          std::size_t src[3];
          for (int a = 0; a < 3; ++a) {
            const int c = perm[std::size_t(a)];
            src[c] = sign[std::size_t(a)] > 0 ? n[a] : g.size[std::size_t(c)] - 1 - n[a];
          }
          out.at(i, j, k) = v.at(src[0], src[1], src[2]);
        }
    return out;
  }
  // Oblique: the box of the voxel centres, the finest spacing.
  Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (int c = 0; c < 8; ++c) {
    const auto p =
        g.to_physical(c & 1 ? double(g.size[0] - 1) : 0.0, c & 2 ? double(g.size[1] - 1) : 0.0, c & 4 ? double(g.size[2] - 1) : 0.0);
    for (int a = 0; a < 3; ++a)
      lo[std::size_t(a)] = std::min(lo[std::size_t(a)], p[std::size_t(a)]),
      hi[std::size_t(a)] = std::max(hi[std::size_t(a)], p[std::size_t(a)]);
  }
  const double h = std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
  for (int a = 0; a < 3; ++a) {
    o.spacing[std::size_t(a)] = h;
    o.size[std::size_t(a)] = std::size_t(std::floor((hi[std::size_t(a)] - lo[std::size_t(a)]) / h + 1e-9)) + 1;
    o.origin[std::size_t(a)] = lo[std::size_t(a)];
  }
  Volume<T> out(o, outside);
  for (std::size_t k = 0; k < o.size[2]; ++k)
    for (std::size_t j = 0; j < o.size[1]; ++j)
      for (std::size_t i = 0; i < o.size[0]; ++i) {
        std::size_t lin;
        if (g.nearest_voxel(o.to_physical(double(i), double(j), double(k)), &lin)) out.at(i, j, k) = v.data[lin];
      }
  return out;
}

}  // namespace lungmps::seg
