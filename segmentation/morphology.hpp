#pragma once
// Binary morphology on label volumes with Euclidean balls in millimetres.
#include <array>

#include "particles/grid.hpp"

namespace lungmps::seg {

LabelVolume dilate(const LabelVolume& m, double r_mm);
LabelVolume erode(const LabelVolume& m, double r_mm);
LabelVolume closing(const LabelVolume& m, double r_mm);
LabelVolume opening(const LabelVolume& m, double r_mm);
// Signed distance (mm) to the surface of mask != 0 as a continuous position would see it: the voxel
// faces between foreground and background (where the label map's iso-0.5 surface lies), not the
// boundary voxel centres. With d the distance from a voxel centre to the nearest centre of the other
// side (background to foreground outside, foreground to background inside), the surface lies half a
// voxel pitch short of it: sign * (d - h_n / 2), with h_n = 1 / |(g_x/h_x, g_y/h_y, g_z/h_z)| the
// pitch along the unit gradient g of the map (h_x for a face across x). Negative inside.
Volume<float> surface_signed_distance_mm(const LabelVolume& m);
// Fills background regions of each slice across image axis `ax` that do not reach the slice border.
LabelVolume fill_holes_2d(const LabelVolume& m, int ax);

}  // namespace lungmps::seg

namespace lungmps::seg {

// Index box [lo, hi) of the voxels of m != 0 grown by `margin` voxels per axis, clamped to the grid.
struct Box {
  std::array<long, 3> lo{0, 0, 0}, hi{0, 0, 0};
  bool empty() const { return hi[0] <= lo[0] || hi[1] <= lo[1] || hi[2] <= lo[2]; }
};
Box bounding_box(const LabelVolume& m, const std::array<long, 3>& margin);

// The grid of box b of grid g (the same physical frame).
inline ImageGrid box_grid(const ImageGrid& g, const Box& b) {
  ImageGrid out = g;
  for (int a = 0; a < 3; ++a) out.size[a] = std::size_t(b.hi[a] - b.lo[a]);
  out.origin = g.to_physical(double(b.lo[0]), double(b.lo[1]), double(b.lo[2]));
  return out;
}

// A sub-volume (its grid keeps the physical frame) and its inverse.
template <typename T>
Volume<T> crop(const Volume<T>& v, const Box& b) {
  Volume<T> out(box_grid(v.grid, b));
  for (long k = b.lo[2]; k < b.hi[2]; ++k)
    for (long j = b.lo[1]; j < b.hi[1]; ++j)
      for (long i = b.lo[0]; i < b.hi[0]; ++i)
        out.at(std::size_t(i - b.lo[0]), std::size_t(j - b.lo[1]), std::size_t(k - b.lo[2])) =
            v.at(std::size_t(i), std::size_t(j), std::size_t(k));
  return out;
}
template <typename T>
void paste(Volume<T>& dst, const Volume<T>& src, const Box& b) {
  for (long k = b.lo[2]; k < b.hi[2]; ++k)
    for (long j = b.lo[1]; j < b.hi[1]; ++j)
      for (long i = b.lo[0]; i < b.hi[0]; ++i)
        dst.at(std::size_t(i), std::size_t(j), std::size_t(k)) =
            src.at(std::size_t(i - b.lo[0]), std::size_t(j - b.lo[1]), std::size_t(k - b.lo[2]));
}

}  // namespace lungmps::seg
