#include "pipeline/compare/compare_ops.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/voxelize.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps {

namespace fs = std::filesystem;

namespace {
// Each start voxel where the forward field is defined, pushed to the nearest voxel q of the target
// grid: f(q, i, j, k, X) with X the voxel's position (mm). warp_labels moves labels along it and
// pullback_field seeds its inverse iteration with it: the same push.
template <typename F>
void for_each_pushed_voxel(const VectorVolume& fw, const LabelVolume& def, const ImageGrid& target, F&& f) {
  const auto& g = fw.grid;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        if (!def.at(i, j, k)) continue;
        const auto X = g.to_physical(double(i), double(j), double(k));
        const auto& d = fw.at(i, j, k);
        std::size_t q;
        if (target.nearest_voxel({X[0] + d[0], X[1] + d[1], X[2] + d[2]}, &q)) f(q, i, j, k, X);
      }
}
}  // namespace

// Moves the voxels of the start label map by the particle field into the end grid (nearest voxel),
// then closes the small gaps that forward mapping leaves. With `forward`, also the field itself on
// the start grid (mm; zero where undefined) and `defined` (1 where a tissue voxel has particles
// within the field's support).
LabelVolume warp_labels(const LabelVolume& start, const ImageGrid& target, const DisplacementField& u, VectorVolume* forward,
                        LabelVolume* defined) {
  LabelVolume out(target);
  const auto& g = start.grid;
  VectorVolume fw(g, {0.f, 0.f, 0.f});
  LabelVolume def(g);
  // The field at every tissue voxel (the costly part, slice by slice side by side), then the push.
#pragma omp parallel for schedule(dynamic, 1)
  for (long k = 0; k < long(g.size[2]); ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto l = start.at(i, j, std::size_t(k));
        if (!l || l == label::airways) continue;
        Vec3d d;
        if (!u.at(g.to_physical(double(i), double(j), double(k)), &d)) continue;
        fw.at(i, j, std::size_t(k)) = {float(d[0]), float(d[1]), float(d[2])};
        def.at(i, j, std::size_t(k)) = 1;
      }
  for_each_pushed_voxel(fw, def, target,
                        [&](std::size_t q, std::size_t i, std::size_t j, std::size_t k, const Vec3d&) { out.data[q] = start.at(i, j, k); });
  if (forward) *forward = std::move(fw);
  if (defined) *defined = std::move(def);
  // Per label, a closing of one voxel fills the holes of forward mapping in expanded tissue. Each
  // closing runs on the label's bounding box with a margin of twice the radius and a voxel (its
  // dilation reaches r beyond the label, its erosion reads r beyond that): the same voxels as on
  // the whole grid, at the cost of the box.
  LabelVolume res(target);
  const double r = std::max({target.spacing[0], target.spacing[1], target.spacing[2]});
  std::array<long, 3> margin{};
  for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = 2 * long(std::ceil(r / target.spacing[std::size_t(a)])) + 2;
  std::array<std::size_t, 256> count{};
  for (auto x : out.data) ++count[x];
  for (int l = 1; l < 256; ++l) {
    if (!count[std::size_t(l)]) continue;
    const auto one = seg::select_label(out, std::uint8_t(l));
    const auto box = seg::bounding_box(one, margin);
    const auto m = seg::closing(seg::crop(one, box), r);
    for (long k = box.lo[2]; k < box.hi[2]; ++k)
      for (long j = box.lo[1]; j < box.hi[1]; ++j)
        for (long i = box.lo[0]; i < box.hi[0]; ++i) {
          const auto q = target.linear(std::size_t(i), std::size_t(j), std::size_t(k));
          if (m.at(std::size_t(i - box.lo[0]), std::size_t(j - box.lo[1]), std::size_t(k - box.lo[2])) &&
              (res.data[q] == 0 || out.data[q] == l))
            res.data[q] = std::uint8_t(l);
        }
  }
  return res;
}

// The pull-back field on the end grid (ITK's and plastimatch's convention for warping: output(y) =
// input(y + u(y))): for each voxel y of the deformed labels and within four voxels of them, the
// start point X with X + u(X) = y, found by fixed-point iteration X <- y - u(X) from the start voxel
// the forward field (warp_labels') put nearest (or a neighbour's); u(y) = X - y where the iteration
// lands within a quarter voxel of y (outside the tissue too, where the particles' field reaches: a
// warp then lands on background there). `defined` is 1 where it does.
void pullback_field(const VectorVolume& forward, const LabelVolume& forward_defined, const LabelVolume& deformed,
                    const DisplacementField& u, VectorVolume* back, LabelVolume* defined) {
  const auto& t = deformed.grid;
  *back = VectorVolume(t, {0.f, 0.f, 0.f});
  *defined = LabelVolume(t);
  // The work is confined to the box of the pushed voxels and four voxels around it (the seed
  // passes below reach no further); seeds and flags are kept for that box only.
  long lo[3] = {long(t.size[0]), long(t.size[1]), long(t.size[2])}, hi[3] = {-1, -1, -1};
  for_each_pushed_voxel(forward, forward_defined, t, [&](std::size_t q, std::size_t, std::size_t, std::size_t, const Vec3d&) {
    const long idx[3] = {long(q % t.size[0]), long((q / t.size[0]) % t.size[1]), long(q / (t.size[0] * t.size[1]))};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], idx[a]);
      hi[a] = std::max(hi[a], idx[a]);
    }
  });
  if (hi[0] < 0) return;  // nothing lands on the end grid
  constexpr int passes = 4;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max(0L, lo[a] - passes);
    hi[a] = std::min(long(t.size[std::size_t(a)]) - 1, hi[a] + passes);
  }
  const long n[3] = {hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1};
  auto box = [&](long i, long j, long k) { return std::size_t((i - lo[0]) + n[0] * ((j - lo[1]) + n[1] * (k - lo[2]))); };
  std::vector<Vec3d> seed(std::size_t(n[0] * n[1] * n[2]), Vec3d{0, 0, 0});
  std::vector<std::uint8_t> has(seed.size(), 0);
  for_each_pushed_voxel(forward, forward_defined, t, [&](std::size_t q, std::size_t, std::size_t, std::size_t, const Vec3d& X) {
    const auto b = box(long(q % t.size[0]), long((q / t.size[0]) % t.size[1]), long(q / (t.size[0] * t.size[1])));
    seed[b] = X;
    has[b] = 1;
  });
  // Voxels without a seed (forward mapping leaves holes where tissue expands, and the band around
  // the tissue has none) take a neighbour's, four times over. A pass writes only voxels without a
  // seed and reads only voxels with one, so its slices run side by side.
  for (int pass = 0; pass < passes; ++pass) {
    auto h2 = has;
#pragma omp parallel for schedule(static)
    for (long k = lo[2]; k <= hi[2]; ++k)
      for (long j = lo[1]; j <= hi[1]; ++j)
        for (long i = lo[0]; i <= hi[0]; ++i) {
          const auto q = box(i, j, k);
          if (has[q]) continue;
          for (int c = 0; c < 27 && !h2[q]; ++c) {
            const long a = i + c % 3 - 1, b = j + (c / 3) % 3 - 1, e = k + c / 9 - 1;
            if (a < lo[0] || b < lo[1] || e < lo[2] || a > hi[0] || b > hi[1] || e > hi[2]) continue;
            const auto r = box(a, b, e);
            if (has[r]) {
              seed[q] = seed[r];
              h2[q] = 1;
            }
          }
        }
    has.swap(h2);
  }
  const double tol = 0.25 * std::min({t.spacing[0], t.spacing[1], t.spacing[2]});
#pragma omp parallel for schedule(dynamic, 4)
  for (long k = lo[2]; k <= hi[2]; ++k)
    for (long j = lo[1]; j <= hi[1]; ++j)
      for (long i = lo[0]; i <= hi[0]; ++i) {
        const auto b = box(i, j, k);
        if (!has[b]) continue;
        const auto q = t.linear(std::size_t(i), std::size_t(j), std::size_t(k));
        const auto y = t.to_physical(double(i), double(j), double(k));
        Vec3d X = seed[b], d{0, 0, 0};
        bool ok = true;
        for (int it = 0; it < 20 && ok; ++it) {
          ok = u.at(X, &d);
          if (!ok) break;
          double step2 = 0;
          for (int a = 0; a < 3; ++a) {
            const double nx = y[std::size_t(a)] - d[std::size_t(a)];
            step2 += (nx - X[std::size_t(a)]) * (nx - X[std::size_t(a)]);
            X[std::size_t(a)] = nx;
          }
          if (step2 < 1e-2 * tol * tol) break;  // converged (a step under a tenth of the tolerance): the residual check below decides
        }
        if (!ok || !u.at(X, &d)) continue;
        double r2 = 0;
        for (int a = 0; a < 3; ++a) r2 += std::pow(X[std::size_t(a)] + d[std::size_t(a)] - y[std::size_t(a)], 2);
        if (r2 > tol * tol) continue;
        back->data[q] = {float(X[0] - y[0]), float(X[1] - y[1]), float(X[2] - y[2])};
        defined->data[q] = 1;
      }
}

// The start labels warped by the pull-back field: out(y) = start(y + u(y)) (nearest voxel) where
// `back_defined` is 1, `pushed` (the forward-mapped labels) elsewhere.
LabelVolume pull_labels_back(const LabelVolume& start, const VectorVolume& back, const LabelVolume& back_defined,
                             const LabelVolume& pushed) {
  LabelVolume out = pushed;
  const auto& t = back.grid;
  for (std::size_t k = 0; k < t.size[2]; ++k)
    for (std::size_t j = 0; j < t.size[1]; ++j)
      for (std::size_t i = 0; i < t.size[0]; ++i) {
        const auto q = t.linear(i, j, k);
        if (!back_defined.data[q]) continue;
        const auto y = t.to_physical(double(i), double(j), double(k));
        const auto& u = back.data[q];
        std::size_t v;
        const std::uint8_t l = start.grid.nearest_voxel({y[0] + u[0], y[1] + u[1], y[2] + u[2]}, &v) ? start.data[v] : 0;
        out.data[q] = l == label::airways ? label::background : l;  // the airways are not carried (as in warp_labels)
      }
  return out;
}

// The start CT on the pull-back field's grid: out(y) = ct(y + u(y)) (trilinear) where `defined`
// is 1, ct(y) elsewhere (the start CT shows through unmoved, as with plastimatch's warp).
CtVolume pull_ct_back(const CtVolume& ct, const VectorVolume& back, const LabelVolume& defined) {
  const auto& t = back.grid;
  CtVolume out(t);
#pragma omp parallel for schedule(static)
  for (long k = 0; k < long(t.size[2]); ++k)
    for (std::size_t j = 0; j < t.size[1]; ++j)
      for (std::size_t i = 0; i < t.size[0]; ++i) {
        const auto q = t.linear(i, j, std::size_t(k));
        auto y = t.to_physical(double(i), double(j), double(k));
        if (defined.data[q])
          for (int a = 0; a < 3; ++a) y[std::size_t(a)] += back.data[q][std::size_t(a)];
        const auto c = trilinear_cell(ct.grid, y);
        double v = 0;
        for (int e = 0; e < 8; ++e) v += c.weight[e] * ct.data[c.voxel[e]];
        out.data[q] = std::int16_t(std::lround(std::clamp(v, -32768.0, 32767.0)));
      }
  return out;
}

// Normalised cross-correlation and mean |difference| (HU) of two CTs on one grid inside the lungs
// (labels 1 and 2) of `region`.
CtSimilarity ct_similarity(const CtVolume& a, const CtVolume& b, const LabelVolume& region) {
  CtSimilarity r;
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, sd = 0;
  for (std::size_t q = 0; q < a.data.size(); ++q) {
    const auto l = region.data[q];
    if (l != 1 && l != 2) continue;
    const double x = a.data[q], y = b.data[q];
    sa += x;
    sb += y;
    saa += x * x;
    sbb += y * y;
    sab += x * y;
    sd += std::fabs(x - y);
    ++r.n;
  }
  if (!r.n) return r;
  const double n = double(r.n), va = saa / n - sa * sa / n / n, vb = sbb / n - sb * sb / n / n;
  r.ncc = va > 0 && vb > 0 ? (sab / n - sa * sb / n / n) / std::sqrt(va * vb) : 0;
  r.mean_abs = sd / n;
  return r;
}

// SI length of a label, and its LR and AP widths in the upper and lower thirds of its SI range.
// `sup`: the particles' superior_z (+1: +z superior; -1: voxelize found the z axis flipped), so that
// "upper" is the anatomy's.
Extent extent(const LabelVolume& v, std::uint8_t l, double sup) {
  const auto& g = v.grid;
  std::vector<Vec3d> pts;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (v.at(i, j, k) == l) {
          auto p = g.to_physical(double(i), double(j), double(k));
          p[2] *= sup;
          pts.push_back(p);
        }
  Extent e;
  if (pts.empty()) return e;
  double zlo = 1e300, zhi = -1e300;
  for (const auto& p : pts) {
    zlo = std::min(zlo, p[2]);
    zhi = std::max(zhi, p[2]);
  }
  e.si = zhi - zlo;
  auto width = [&](double z0, double z1, int axis) {
    double lo = 1e300, hi = -1e300;
    for (const auto& p : pts)
      if (p[2] >= z0 && p[2] <= z1) {
        lo = std::min(lo, p[std::size_t(axis)]);
        hi = std::max(hi, p[std::size_t(axis)]);
      }
    return hi > lo ? hi - lo : 0.0;
  };
  const double third = e.si / 3;
  e.lr_upper = width(zhi - third, zhi, 0);
  e.ap_upper = width(zhi - third, zhi, 1);
  e.lr_lower = width(zlo, zlo + third, 0);
  e.ap_lower = width(zlo, zlo + third, 1);
  return e;
}

nlohmann::json extent_json(const Extent& e) {
  return {
      {"si_mm", e.si}, {"lr_upper_mm", e.lr_upper}, {"lr_lower_mm", e.lr_lower}, {"ap_upper_mm", e.ap_upper}, {"ap_lower_mm", e.ap_lower}};
}

Deformation deform_labels(const LabelVolume& start, const ImageGrid& target, const DisplacementField& u) {
  Deformation d;
  const LabelVolume pushed = warp_labels(start, target, u, &d.forward, &d.forward_defined);
  pullback_field(d.forward, d.forward_defined, pushed, u, &d.back, &d.back_defined);
  d.labels = pull_labels_back(start, d.back, d.back_defined, pushed);
  return d;
}

Vec3d track_at(const std::vector<std::array<double, 4>>& track, double t) {
  if (track.empty()) throw InputError("track_at: the centroid track is empty");
  if (t <= track.front()[0]) return {track.front()[1], track.front()[2], track.front()[3]};
  if (t >= track.back()[0]) return {track.back()[1], track.back()[2], track.back()[3]};
  const auto it = std::upper_bound(track.begin(), track.end(), t, [](double v, const std::array<double, 4>& r) { return v < r[0]; });
  const auto& b = *it;
  const auto& a = *(it - 1);
  const double w = b[0] > a[0] ? (t - a[0]) / (b[0] - a[0]) : 0;
  return {a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3])};
}

namespace {
// Where a polyline first crosses `level` along axis `along`: its `across` coordinate there.
bool branch_at(const std::vector<Vec3d>& b, int along, int across, double level, double* out) {
  const auto A = std::size_t(along), C = std::size_t(across);
  for (std::size_t i = 1; i < b.size(); ++i) {
    const double u = b[i - 1][A] - level, v = b[i][A] - level;
    if ((u <= 0 && v >= 0) || (u >= 0 && v <= 0)) {
      const double w = u == v ? 0.0 : u / (u - v);
      *out = b[i - 1][C] + w * (b[i][C] - b[i - 1][C]);
      return true;
    }
  }
  return false;
}
}  // namespace

HysteresisLoop hysteresis_loop(const std::vector<Vec3d>& path, int along, int across) {
  HysteresisLoop h;
  if (path.size() < 3) return h;
  const auto A = std::size_t(along), C = std::size_t(across);
  double twice = 0;
  for (std::size_t i = 0; i < path.size(); ++i) {
    const auto& p = path[i];
    const auto& q = path[(i + 1) % path.size()];
    twice += p[A] * q[C] - q[A] * p[C];
  }
  h.area_mm2 = 0.5 * std::fabs(twice);
  std::size_t m = 0;
  for (std::size_t i = 1; i < path.size(); ++i)
    if (std::fabs(path[i][A] - path[0][A]) > std::fabs(path[m][A] - path[0][A])) m = i;
  h.amplitude_mm = std::fabs(path[m][A] - path[0][A]);
  if (m == 0 || h.amplitude_mm == 0) return h;
  const std::vector<Vec3d> out(path.begin(), path.begin() + long(m) + 1);
  std::vector<Vec3d> back(path.begin() + long(m), path.end());
  back.push_back(path[0]);
  for (int k = 0; k <= 40; ++k) {
    const double s = 0.1 + 0.8 * k / 40.0;
    const double level = path[0][A] + s * (path[m][A] - path[0][A]);
    double a = 0, b = 0;
    if (!branch_at(out, along, across, level, &a) || !branch_at(back, along, across, level, &b)) continue;
    if (std::fabs(a - b) > std::fabs(h.width_mm)) {
      h.width_mm = a - b;
      h.width_at_mm = level - path[0][A];
    }
  }
  return h;
}

std::vector<seg::RtRoi> rtstruct_rois(const LabelVolume& v) {
  std::vector<seg::RtRoi> rois;
  const std::pair<std::uint8_t, const char*> names[] = {{label::right_lung, "Lung_R"}, {label::left_lung, "Lung_L"}, {label::tumor, "GTV"}};
  for (const auto& [l, name] : names) {
    seg::RtRoi r;
    r.number = int(l);
    r.name = name;
    r.contours = seg::label_contours(v, l);
    if (!r.contours.empty()) rois.push_back(std::move(r));
  }
  return rois;
}

}  // namespace lungmps
