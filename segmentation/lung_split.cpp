#include "segmentation/lung_split.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <vector>

#include "particles/error.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps::seg {

namespace {

const long kFace[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};

}  // namespace

Vec3d centroid_of(const Volume<std::uint32_t>& lab, std::uint32_t id) {
  const auto& g = lab.grid;
  double c[3] = {0, 0, 0};
  double n = 0;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (lab.data[g.linear(i, j, k)] == id) {
          const auto p = g.to_physical(double(i), double(j), double(k));
          for (int a = 0; a < 3; ++a) c[a] += p[a];
          n += 1;
        }
  return {c[0] / n, c[1] / n, c[2] / n};
}

void geodesic_split(const LabelVolume& mask, const Volume<std::uint32_t>& cores, std::uint32_t ca, std::uint32_t cb, LabelVolume& out,
                    std::uint8_t la, std::uint8_t lb) {
  const auto& g = mask.grid;
  std::deque<std::size_t> q;
  std::vector<std::uint8_t> lab(g.voxel_count(), 0);
  for (std::size_t i = 0; i < lab.size(); ++i) {
    if (!mask.data[i]) continue;
    if (cores.data[i] == ca) {
      lab[i] = la;
      q.push_back(i);
    } else if (cores.data[i] == cb) {
      lab[i] = lb;
      q.push_back(i);
    }
  }
  const long nx = long(g.size[0]), ny = long(g.size[1]);
  while (!q.empty()) {
    const std::size_t c = q.front();
    q.pop_front();
    const long i = long(c % g.size[0]), j = long((c / g.size[0]) % g.size[1]), k = long(c / (g.size[0] * g.size[1]));
    for (const auto& o : kFace) {
      const long a = i + o[0], b = j + o[1], cc = k + o[2];
      if (!g.inside(a, b, cc)) continue;
      const std::size_t n = std::size_t(a + nx * (b + ny * cc));
      if (!mask.data[n] || lab[n]) continue;
      lab[n] = lab[c];
      q.push_back(n);
    }
  }
  for (std::size_t i = 0; i < lab.size(); ++i)
    if (lab[i]) out.data[i] = lab[i];
}

bool split_joined_lungs(const LabelVolume& region, double max_erosion_mm, double min_lr_mm, LabelVolume& out, double* depth_mm) {
  const auto& g = region.grid;
  // Erosion by a ball of radius r keeps the voxels farther than r from every background voxel
  // centre (morphology.hpp's erode): one distance map serves every radius.
  LabelVolume inv(g);
  for (std::size_t i = 0; i < region.data.size(); ++i) inv.data[i] = !region.data[i];
  const auto d = signed_distance_mm(inv);
  const double step = std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
  LabelVolume core(g);
  for (int e = 1; e * step <= max_erosion_mm; ++e) {
    const double r = e * step;
    std::size_t left = 0;
    for (std::size_t i = 0; i < core.data.size(); ++i) left += (core.data[i] = region.data[i] && !(d.data[i] <= r + 1e-3)) != 0;
    if (left == 0) return false;
    const auto cc = connected_components(core);
    if (cc.sizes.size() < 2 || cc.sizes[1] * 8 < cc.sizes[0]) continue;
    const auto c1 = centroid_of(cc.labels, 1), c2 = centroid_of(cc.labels, 2);
    // Two lungs lie side by side: the cores must be apart mostly along the patient's LR axis.
    const double dx = std::fabs(c1[0] - c2[0]), dy = std::fabs(c1[1] - c2[1]), dz = std::fabs(c1[2] - c2[2]);
    if (dx < min_lr_mm || dx < std::max(dy, dz)) continue;
    const bool first_right = c1[0] < c2[0];
    geodesic_split(region, cc.labels, 1, 2, out, first_right ? 1 : 2, first_right ? 2 : 1);
    if (depth_mm) *depth_mm = r;
    return true;
  }
  return false;
}

LungSplit split_lung_label(const LabelVolume& in, const std::string& source) {
  LungSplit r;
  r.labels = in;
  std::size_t n1 = 0, n2 = 0;
  for (auto v : in.data) n1 += v == 1, n2 += v == 2;
  const double vml = in.grid.voxel_volume_mm3() / 1000.0;
  if (n2 || !n1) {
    r.right_ml = double(n1) * vml;
    r.left_ml = double(n2) * vml;
    return r;
  }
  LabelVolume m(in.grid);
  for (std::size_t q = 0; q < in.data.size(); ++q) m.data[q] = in.data[q] == 1;
  auto cc = connected_components(m);
  if (cc.sizes.size() < 2 || double(cc.sizes[1]) < 0.1 * double(cc.sizes[0])) {
    // One body: the lungs touch. Parted at their contact inside the body's box (with a margin that
    // keeps the distances the full grid's), the body's other pieces joining the nearer lung below.
    std::array<long, 3> margin;
    for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = 2;
    LabelVolume body(in.grid);
    for (std::size_t q = 0; q < in.data.size(); ++q) body.data[q] = cc.labels.data[q] == 1;
    const Box b = bounding_box(body, margin);
    LabelVolume sub = crop(body, b), parts(sub.grid);
    double depth = 0;
    if (!split_joined_lungs(sub, 30.0, 40.0, parts, &depth)) {
      r.one_body = true;
      r.right_ml = double(n1) * vml;
      return r;
    }
    LabelVolume full(in.grid);
    paste(full, parts, b);
    for (std::size_t q = 0; q < in.data.size(); ++q) {
      if (in.data[q] != 1) continue;
      if (full.data[q]) r.labels.data[q] = full.data[q];
    }
    r.joined = true;
    r.erosion_mm = depth;
    // The pieces the erosion left unlabelled (none inside the body) and the other bodies of label
    // 1: each joins the lung whose centroid lies nearer along x.
    double sx[3] = {0, 0, 0}, n[3] = {0, 0, 0};
    for (std::size_t k = 0; k < in.grid.size[2]; ++k)
      for (std::size_t j = 0; j < in.grid.size[1]; ++j)
        for (std::size_t i = 0; i < in.grid.size[0]; ++i) {
          const auto v = full.at(i, j, k);
          if (v == 1 || v == 2) sx[v] += in.grid.to_physical(double(i), double(j), double(k))[0], n[v] += 1;
        }
    const double xr = sx[1] / std::max(n[1], 1.0), xl = sx[2] / std::max(n[2], 1.0);
    for (std::size_t k = 0; k < in.grid.size[2]; ++k)
      for (std::size_t j = 0; j < in.grid.size[1]; ++j)
        for (std::size_t i = 0; i < in.grid.size[0]; ++i) {
          const std::size_t q = in.grid.linear(i, j, k);
          if (in.data[q] != 1 || full.data[q]) continue;
          const double x = in.grid.to_physical(double(i), double(j), double(k))[0];
          r.labels.data[q] = std::fabs(x - xr) <= std::fabs(x - xl) ? 1 : 2;
        }
    for (std::size_t q = 0; q < in.data.size(); ++q) {
      if (r.labels.data[q] == 1) r.right_ml += vml;
      if (r.labels.data[q] == 2) r.left_ml += vml;
    }
    r.split = true;
    (void)source;
    return r;
  }
  // Each component's mean x (LPS, mm).
  std::vector<double> sx(cc.sizes.size(), 0.0);
  for (std::size_t k = 0; k < in.grid.size[2]; ++k)
    for (std::size_t j = 0; j < in.grid.size[1]; ++j)
      for (std::size_t i = 0; i < in.grid.size[0]; ++i) {
        const auto c = cc.labels.at(i, j, k);
        if (c) sx[c - 1] += in.grid.to_physical(double(i), double(j), double(k))[0];
      }
  for (std::size_t c = 0; c < sx.size(); ++c) sx[c] /= double(cc.sizes[c]);
  const bool first_right = sx[0] < sx[1];
  const double right_x = first_right ? sx[0] : sx[1], left_x = first_right ? sx[1] : sx[0];
  for (std::size_t q = 0; q < in.data.size(); ++q) {
    const auto c = cc.labels.data[q];
    if (!c) continue;
    const bool right = c == 1 ? first_right : c == 2 ? !first_right : std::fabs(sx[c - 1] - right_x) <= std::fabs(sx[c - 1] - left_x);
    r.labels.data[q] = right ? 1 : 2;
    (right ? r.right_ml : r.left_ml) += vml;
  }
  r.split = true;
  return r;
}

}  // namespace lungmps::seg
