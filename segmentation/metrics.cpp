#include "segmentation/metrics.hpp"

#include "particles/error.hpp"

#include "particles/labels.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "segmentation/itk_ops.hpp"

namespace lungmps::seg {

LabelStats label_stats(const LabelVolume& v, std::uint8_t label) { return all_label_stats(v)[label]; }

std::vector<LabelStats> all_label_stats(const LabelVolume& v) {
  const auto& g = v.grid;
  std::vector<LabelStats> s(256);
  std::vector<std::array<double, 3>> sum(256, {0, 0, 0}), lo(256, {1e300, 1e300, 1e300}), hi(256, {-1e300, -1e300, -1e300});
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto l = v.data[g.linear(i, j, k)];
        ++s[l].voxels;
        const auto p = g.to_physical(double(i), double(j), double(k));
        for (std::size_t a = 0; a < 3; ++a) {
          sum[l][a] += p[a];
          lo[l][a] = std::min(lo[l][a], p[a]);
          hi[l][a] = std::max(hi[l][a], p[a]);
        }
      }
  for (std::size_t l = 0; l < 256; ++l) {
    s[l].volume_ml = double(s[l].voxels) * g.voxel_volume_mm3() / 1000.0;
    if (s[l].voxels)
      for (std::size_t a = 0; a < 3; ++a) {
        s[l].centroid_mm[a] = sum[l][a] / double(s[l].voxels);
        s[l].bbox_min_mm[a] = lo[l][a];
        s[l].bbox_max_mm[a] = hi[l][a];
      }
  }
  return s;
}

SuperiorCue superior_cue(const LabelVolume& v, std::uint8_t label) {
  const auto& g = v.grid;
  // The image axis whose direction has the largest patient-z component.
  int za = 0;
  for (int a = 1; a < 3; ++a)
    if (std::fabs(g.direction[6 + std::size_t(a)]) > std::fabs(g.direction[6 + std::size_t(za)])) za = a;
  const int ua = (za + 1) % 3, va = (za + 2) % 3;
  const std::size_t nu = g.size[std::size_t(ua)], nv = g.size[std::size_t(va)];
  std::vector<double> top(nu * nv, -1e300), bot(nu * nv, 1e300), px(nu * nv, 0), py(nu * nv, 0);
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        if (v.data[g.linear(i, j, k)] != label) continue;
        const std::size_t idx[3] = {i, j, k};
        const std::size_t c = idx[ua] + nu * idx[va];
        const auto p = g.to_physical(double(i), double(j), double(k));
        if (top[c] < -1e299) {
          px[c] = p[0];
          py[c] = p[1];
        }
        top[c] = std::max(top[c], p[2]);
        bot[c] = std::min(bot[c], p[2]);
      }
  SuperiorCue cue;
  double cx = 0, cy = 0;
  for (std::size_t c = 0; c < top.size(); ++c)
    if (top[c] > -1e299) {
      ++cue.columns;
      cx += px[c];
      cy += py[c];
    }
  if (cue.columns < 3) return cue;
  cx /= double(cue.columns);
  cy /= double(cue.columns);
  // Pearson correlation of the columns' distance from the centroid with h (top or bottom z).
  auto corr = [&](const std::vector<double>& h) {
    double sr = 0, sh = 0, srr = 0, shh = 0, srh = 0;
    for (std::size_t c = 0; c < h.size(); ++c) {
      if (top[c] < -1e299) continue;
      const double r = std::hypot(px[c] - cx, py[c] - cy);
      sr += r;
      sh += h[c];
      srr += r * r;
      shh += h[c] * h[c];
      srh += r * h[c];
    }
    const double n = double(cue.columns);
    const double vr = srr - sr * sr / n, vh = shh - sh * sh / n;
    return vr > 0 && vh > 0 ? (srh - sr * sh / n) / std::sqrt(vr * vh) : 0.0;
  };
  cue.top_r = corr(top);
  cue.bottom_r = corr(bot);
  return cue;
}

double dice(const LabelVolume& a, std::uint8_t la, const LabelVolume& b, std::uint8_t lb) {
  std::size_t na = 0, nb = 0, both = 0;
  for (std::size_t i = 0; i < a.data.size(); ++i) {
    const bool x = a.data[i] == la, y = b.data[i] == lb;
    na += x;
    nb += y;
    both += x && y;
  }
  return na + nb ? 2.0 * double(both) / double(na + nb) : 1.0;
}

LabelVolume select_label(const LabelVolume& v, std::uint8_t l) {
  LabelVolume m(v.grid);
  for (std::size_t i = 0; i < v.data.size(); ++i) m.data[i] = l ? v.data[i] == l : v.data[i] != 0;
  return m;
}

namespace {
std::vector<std::size_t> boundary_voxels(const LabelVolume& m) {
  std::vector<std::size_t> out;
  const auto& g = m.grid;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const std::size_t lin = g.linear(i, j, k);
        if (!m.data[lin]) continue;
        bool edge = false;
        const long d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
        for (const auto& o : d) {
          const long a = long(i) + o[0], b = long(j) + o[1], c = long(k) + o[2];
          if (!g.inside(a, b, c) || !m.data[g.linear(std::size_t(a), std::size_t(b), std::size_t(c))]) {
            edge = true;
            break;
          }
        }
        if (edge) out.push_back(lin);
      }
  return out;
}
}  // namespace

SurfaceDistance surface_distance(const LabelVolume& a, std::uint8_t la, const LabelVolume& b, std::uint8_t lb) {
  const auto ma = select_label(a, la), mb = select_label(b, lb);
  const auto da = signed_distance_mm(ma), db = signed_distance_mm(mb);
  std::vector<double> d;
  for (auto lin : boundary_voxels(ma)) d.push_back(std::fabs(db.data[lin]));
  for (auto lin : boundary_voxels(mb)) d.push_back(std::fabs(da.data[lin]));
  SurfaceDistance s;
  if (d.empty()) return s;
  double sum = 0;
  for (double x : d) sum += x;
  s.mean_mm = sum / double(d.size());
  std::sort(d.begin(), d.end());
  s.p95_mm = d[std::min(d.size() - 1, std::size_t(0.95 * double(d.size())))];
  s.max_mm = d.back();
  return s;
}

LabelVolume resample_nearest(const LabelVolume& src, const ImageGrid& target) {
  LabelVolume out(target);
  const auto& g = src.grid;
  for (std::size_t k = 0; k < target.size[2]; ++k)
    for (std::size_t j = 0; j < target.size[1]; ++j)
      for (std::size_t i = 0; i < target.size[0]; ++i) {
        std::size_t lin;
        if (g.nearest_voxel(target.to_physical(double(i), double(j), double(k)), &lin)) out.at(i, j, k) = src.data[lin];
      }
  return out;
}

}  // namespace lungmps::seg

namespace lungmps::seg {

const char* label_name(std::uint8_t l) { return lungmps::label_name(l); }
std::string label_key(std::uint8_t l) { return lungmps::label_key(l); }

nlohmann::json label_report(const LabelVolume& v) {
  nlohmann::json j = nlohmann::json::object();
  std::vector<std::size_t> count(256, 0);
  for (auto x : v.data) ++count[x];
  for (int l = 1; l < 256; ++l) {
    if (!count[std::size_t(l)]) continue;
    const auto s = label_stats(v, std::uint8_t(l));
    const std::string name = label_key(std::uint8_t(l));
    j[name] = {
        {"label", l},
        {"voxels", s.voxels},
        {"volume_ml", s.volume_ml},
        {"centroid_mm", {s.centroid_mm[0], s.centroid_mm[1], s.centroid_mm[2]}},
        {"bbox_mm", {{s.bbox_min_mm[0], s.bbox_min_mm[1], s.bbox_min_mm[2]}, {s.bbox_max_mm[0], s.bbox_max_mm[1], s.bbox_max_mm[2]}}}};
  }
  return j;
}

FrameCheck check_frame(const LabelVolume& labels, const std::string& want, const std::string& source,
                       const std::function<void(const std::string&)>& warn) {
  std::vector<std::size_t> count(256, 0);
  for (auto v : labels.data) ++count[v];
  // The frame is checked, not trusted: label 1 (right lung) lies on the patient's right (smaller
  // x in LPS) of label 2 in every map lungmps writes; the other way round means swapped labels or
  // a flipped x axis, and left/right results (and a rib cage or scene region by side) would be wrong.
  if (count[1] && count[2]) {
    const auto r = seg::label_stats(labels, 1), l = seg::label_stats(labels, 2);
    if (r.centroid_mm[0] > l.centroid_mm[0])
      warn(source + ": label 1 (right lung, centroid x " + std::to_string(r.centroid_mm[0]) +
           " mm) lies on the patient's left of label 2 (x " + std::to_string(l.centroid_mm[0]) +
           " mm; LPS: +x is the patient's left): swapped labels or a flipped x axis?");
  }
  // The superior axis is checked the same way, from the lungs' shapes (seg::superior_cue): the
  // apex and the base both bow towards the superior side.
  FrameCheck fc;
  double& superior_z = fc.superior_z;
  {
    if (want != "auto" && want != "+z" && want != "-z") throw UsageError("--superior '" + want + "' is not known (known: auto, +z, -z)");
    nlohmann::json cues = nlohmann::json::array();
    int plus = 0, minus = 0;
    std::string seen;
    for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
      if (!count[l]) continue;
      const auto c = seg::superior_cue(labels, l);
      cues.push_back({{"label", l}, {"columns", c.columns}, {"top_r", c.top_r}, {"bottom_r", c.bottom_r}, {"verdict", c.verdict()}});
      plus += c.verdict() > 0;
      minus += c.verdict() < 0;
      seen += (seen.empty() ? "" : "; ") + std::string("label ") + std::to_string(l) + ": top r " + std::to_string(c.top_r) +
              ", bottom r " + std::to_string(c.bottom_r);
    }
    const bool flipped = minus > 0 && plus == 0;
    if (want == "auto") {
      if (flipped) {
        superior_z = -1;
        warn(source + ": the lungs' apex and base both bow towards -z (" + seen +
             "; the correlation of a column's top and bottom z with its distance from the centre, negative when "
             "+z is superior): the z axis looks flipped; taking -z as superior for the scene's top and bottom "
             "(--superior +z to keep the frame's)");
      }
    } else {
      superior_z = want == "+z" ? 1 : -1;
      if ((superior_z > 0 && flipped) || (superior_z < 0 && plus > 0 && minus == 0))
        warn(source + ": --superior " + want + " disagrees with the lungs' shapes (" + seen + ")");
    }
    fc.record = {{"superior_z", superior_z}, {"superior", want}, {"cues", cues}};
  }
  return fc;
}

}  // namespace lungmps::seg
