#include "segmentation/morphology.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "segmentation/itk_ops.hpp"

namespace lungmps::seg {

// Morphology with a Euclidean ball of radius r (mm, between voxel centres), through distance maps:
// dilation adds the voxels whose centre lies within r of a foreground voxel centre; erosion is the
// dual (the complement dilated), so that closing and opening neither grow nor shrink a flat face.
LabelVolume dilate(const LabelVolume& m, double r_mm) {
  const auto d = signed_distance_mm(m);
  LabelVolume out(m.grid);
  for (std::size_t i = 0; i < d.data.size(); ++i) out.data[i] = m.data[i] || d.data[i] <= r_mm + 1e-3;
  return out;
}

LabelVolume erode(const LabelVolume& m, double r_mm) {
  LabelVolume inv(m.grid);
  for (std::size_t i = 0; i < m.data.size(); ++i) inv.data[i] = !m.data[i];
  const auto grown = dilate(inv, r_mm);
  LabelVolume out(m.grid);
  for (std::size_t i = 0; i < m.data.size(); ++i) out.data[i] = m.data[i] && !grown.data[i];
  return out;
}

Volume<float> surface_signed_distance_mm(const LabelVolume& m) {
  // Unsigned parts with one meaning each: Maurer's map is positive outside as the distance to the
  // nearest foreground voxel centre (its inside values follow a contour convention of its own), so
  // the inside part is the outside part of the complement.
  std::size_t fg = 0;
  for (auto x : m.data) fg += x != 0;
  const auto& g = m.grid;
  Volume<float> d(g);
  const double big = double(g.size[0]) * g.spacing[0] + double(g.size[1]) * g.spacing[1] + double(g.size[2]) * g.spacing[2];
  if (fg == 0 || fg == m.data.size()) {
    for (auto& x : d.data) x = float(fg ? -big : big);
    return d;
  }
  LabelVolume inv(g);
  for (std::size_t i = 0; i < m.data.size(); ++i) inv.data[i] = !m.data[i];
  const auto out = signed_distance_mm(m), in = signed_distance_mm(inv);
  for (std::size_t i = 0; i < d.data.size(); ++i) d.data[i] = m.data[i] ? -in.data[i] : out.data[i];
  const Volume<float> raw = d;
  const long n[3] = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
  const double hmin = std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
#pragma omp parallel for schedule(static)
  for (long k = 0; k < n[2]; ++k)
    for (long j = 0; j < n[1]; ++j)
      for (long i = 0; i < n[0]; ++i) {
        double gr[3];  // gradient of the voxel-centre map
        central_difference(raw, i, j, k, gr);
        const double gl = std::sqrt(gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]);
        double h = hmin;
        if (gl > 1e-9) {
          double q = 0;
          for (int a = 0; a < 3; ++a) {
            const double c2 = gr[a] / gl / g.spacing[std::size_t(a)];
            q += c2 * c2;
          }
          h = 1 / std::sqrt(q);
        }
        const std::size_t lin = g.linear(std::size_t(i), std::size_t(j), std::size_t(k));
        const double v = raw.data[lin];
        d.data[lin] = float(v > 0 ? v - 0.5 * h : v + 0.5 * h);
      }
  return d;
}

LabelVolume closing(const LabelVolume& m, double r_mm) { return erode(dilate(m, r_mm), r_mm); }
LabelVolume opening(const LabelVolume& m, double r_mm) { return dilate(erode(m, r_mm), r_mm); }

// Fills background regions of each slice (along image axis `ax`) that do not reach the slice border.
LabelVolume fill_holes_2d(const LabelVolume& m, int ax) {
  const auto& g = m.grid;
  const int u = (ax + 1) % 3, v = (ax + 2) % 3;
  LabelVolume out = m;
  const long nu = long(g.size[u]), nv = long(g.size[v]);
  std::vector<std::uint8_t> seen;
  std::vector<long> stack;
  for (std::size_t s = 0; s < g.size[ax]; ++s) {
    auto lin = [&](long a, long b) {
      std::size_t idx[3];
      idx[ax] = s;
      idx[u] = std::size_t(a);
      idx[v] = std::size_t(b);
      return g.linear(idx[0], idx[1], idx[2]);
    };
    seen.assign(std::size_t(nu * nv), 0);
    stack.clear();
    for (long a = 0; a < nu; ++a)
      for (long b = 0; b < nv; ++b)
        if ((a == 0 || b == 0 || a == nu - 1 || b == nv - 1) && !m.data[lin(a, b)]) {
          seen[std::size_t(a * nv + b)] = 1;
          stack.push_back(a * nv + b);
        }
    while (!stack.empty()) {
      const long c = stack.back();
      stack.pop_back();
      const long a = c / nv, b = c % nv;
      const long nb[4][2] = {{a + 1, b}, {a - 1, b}, {a, b + 1}, {a, b - 1}};
      for (const auto& n : nb) {
        if (n[0] < 0 || n[1] < 0 || n[0] >= nu || n[1] >= nv) continue;
        const long id = n[0] * nv + n[1];
        if (seen[std::size_t(id)] || m.data[lin(n[0], n[1])]) continue;
        seen[std::size_t(id)] = 1;
        stack.push_back(id);
      }
    }
    for (long a = 0; a < nu; ++a)
      for (long b = 0; b < nv; ++b)
        if (!seen[std::size_t(a * nv + b)]) out.data[lin(a, b)] = 1;
  }
  return out;
}

}  // namespace lungmps::seg

namespace lungmps::seg {

Box bounding_box(const LabelVolume& m, const std::array<long, 3>& margin) {
  const auto& g = m.grid;
  Box b;
  b.lo = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
  b.hi = {0, 0, 0};
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (m.data[g.linear(i, j, k)]) {
          const long idx[3] = {long(i), long(j), long(k)};
          for (int a = 0; a < 3; ++a) {
            b.lo[a] = std::min(b.lo[a], idx[a]);
            b.hi[a] = std::max(b.hi[a], idx[a] + 1);
          }
        }
  if (b.empty()) return Box{};
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = std::max(0L, b.lo[a] - margin[a]);
    b.hi[a] = std::min(long(g.size[a]), b.hi[a] + margin[a]);
  }
  return b;
}

}  // namespace lungmps::seg
