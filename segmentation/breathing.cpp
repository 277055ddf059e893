// The population breathing model (segmentation/breathing.hpp).
#include "segmentation/breathing.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "segmentation/metrics.hpp"

namespace lungmps::seg {

BreathingModel read_breathing_model(ConfigReader& r) {
  BreathingModel m;
  m.si_fraction = r.number("si_fraction", m.si_fraction, Range::closed(0, 1),
                           "the share of ln(volume ratio) taken by the superior-inferior stretch (the diaphragm)");
  m.ap_fraction = r.number("ap_fraction", m.ap_fraction, Range::closed(0, 1),
                           "the share taken by the anterior-posterior stretch (the ribs' pump handle)");
  m.lr_fraction =
      r.number("lr_fraction", m.lr_fraction, Range::closed(0, 1), "the share taken by the left-right stretch (the ribs' bucket handle)");
  if (std::fabs(m.si_fraction + m.ap_fraction + m.lr_fraction - 1) > 1e-9)
    r.fail("si_fraction", "plus ap_fraction and lr_fraction must be 1 (they share the volume ratio)");
  if (m.si_fraction <= 0) r.fail("si_fraction", "must be above 0 (a diaphragm excursion is turned into a volume ratio through it)");
  return m;
}

BreathingTrace read_breathing_trace(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open the breathing trace");
  BreathingTrace tr;
  std::string line;
  int ln = 0;
  while (std::getline(f, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    if (tr.kind.empty()) {
      if (line == "time_s,volume_change_ml") tr.kind = "volume_change_ml";
      else if (line == "time_s,diaphragm_mm") tr.kind = "diaphragm_mm";
      else throw InputError(path + ":" + std::to_string(ln) + ": the header must be time_s,volume_change_ml or time_s,diaphragm_mm");
      continue;
    }
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream is(line);
    double t = 0, v = 0;
    std::string rest;
    if (!(is >> t >> v) || (is >> rest))
      throw InputError(path + ":" + std::to_string(ln) + ": not a row time_s," + tr.kind + " (two numbers)");
    if (!std::isfinite(t) || !std::isfinite(v)) throw InputError(path + ":" + std::to_string(ln) + ": holds a non-finite number");
    if (t < 0 || (!tr.samples.empty() && t <= tr.samples.back().first))
      throw InputError(path + ":" + std::to_string(ln) + ": times must increase from 0 or later");
    tr.samples.push_back({t, v});
    if (std::fabs(v) > std::fabs(tr.samples[tr.peak].second)) tr.peak = tr.samples.size() - 1;
  }
  if (tr.kind.empty()) throw InputError(path + ": empty (a breathing trace is a CSV time_s,volume_change_ml or time_s,diaphragm_mm)");
  if (tr.samples.size() < 2) throw InputError(path + ": a breathing trace needs two samples or more");
  if (tr.samples[tr.peak].second == 0) throw InputError(path + ": the amplitude is 0 throughout; nothing breathes");
  return tr;
}

double lungs_volume_ml(const LabelVolume& v) {
  std::size_t n = 0;
  for (auto l : v.data) n += l == 1 || l == 2;
  return double(n) * v.grid.voxel_volume_mm3() / 1000.0;
}

std::vector<LungBreathing> breathing_maps(const LabelVolume& start, const BreathingAmplitude& amp, const BreathingModel& model,
                                          double superior_z, const std::string& source) {
  if (!std::isfinite(amp.value)) throw InputError(source + ": the breathing amplitude " + amp.kind + " is not finite");
  std::vector<LungBreathing> out;
  double total_ml = 0;
  const auto stats = all_label_stats(start);
  for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
    const auto& st = stats[l];
    if (!st.voxels) continue;
    LungBreathing b;
    b.label = l;
    b.start_ml = st.volume_ml;
    b.height_mm = st.bbox_max_mm[2] - st.bbox_min_mm[2];
    // The anchors: the medial wall (label 1 the right lung, at smaller x in LPS), the posterior
    // wall (+y), the apex (the superior end).
    b.anchor_mm = {l == 1 ? st.bbox_max_mm[0] : st.bbox_min_mm[0], st.bbox_max_mm[1],
                   superior_z > 0 ? st.bbox_max_mm[2] : st.bbox_min_mm[2]};
    total_ml += b.start_ml;
    out.push_back(b);
  }
  if (out.empty()) throw InputError(source + ": holds neither lung (labels 1 and 2); the breathing model moves the lungs");
  const double f[3] = {model.lr_fraction, model.ap_fraction, model.si_fraction};
  for (auto& b : out) {
    double log_r = 0;
    if (amp.kind == "volume_change_ml") {
      log_r = std::log1p(amp.value / total_ml);
    } else if (amp.kind == "diaphragm_mm") {
      if (!(b.height_mm > 0))
        throw InputError(source + ": " + label_key(b.label) + " has no height; a diaphragm excursion cannot scale it");
      log_r = std::log1p(amp.value / b.height_mm) / model.si_fraction;
    } else {
      throw UsageError("breathing amplitude '" + amp.kind + "' is not known (known: volume_change_ml, diaphragm_mm)");
    }
    if (!std::isfinite(log_r) || std::exp(log_r) < 0.3 || std::exp(log_r) > 3)
      throw InputError(source + ": " + amp.kind + " " + format_number(amp.value) + " asks " + label_key(b.label) +
                       " for a volume ratio outside 0.3-3 (" + format_number(std::exp(log_r), 4) + ")");
    for (int a = 0; a < 3; ++a) b.stretch[std::size_t(a)] = std::exp(f[a] * log_r);
    b.map.A = {b.stretch[0], 0, 0, 0, b.stretch[1], 0, 0, 0, b.stretch[2]};
    b.map.centre = b.anchor_mm;
    b.map.t = {0, 0, 0};
  }
  return out;
}

LabelVolume carry_labels(const LabelVolume& start, const std::vector<LungBreathing>& lungs) {
  const auto& g = start.grid;
  // Each label's lung: its own, or the lung whose centroid is nearest the label's.
  std::vector<int> host(256, -1);
  const auto stats = all_label_stats(start);
  for (int l = 1; l < 256; ++l) {
    if (!stats[std::size_t(l)].voxels) continue;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < lungs.size(); ++k) {
      if (lungs[k].label == l) {
        host[std::size_t(l)] = int(k);
        break;
      }
      const auto& a = stats[std::size_t(l)].centroid_mm;
      const auto& b = stats[lungs[k].label].centroid_mm;
      const double d = std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
      if (d < best) {
        best = d;
        host[std::size_t(l)] = int(k);
      }
    }
  }
  // The output grid: the start's, grown (in its own index frame) to hold every carried label box.
  double lo[3] = {0, 0, 0}, hi[3] = {double(g.size[0] - 1), double(g.size[1] - 1), double(g.size[2] - 1)};
  for (int l = 1; l < 256; ++l) {
    const auto& st = stats[std::size_t(l)];
    if (!st.voxels || host[std::size_t(l)] < 0) continue;
    const auto& m = lungs[std::size_t(host[std::size_t(l)])].map;
    for (int c = 0; c < 8; ++c) {
      const Vec3d p{c & 1 ? st.bbox_max_mm[0] : st.bbox_min_mm[0], c & 2 ? st.bbox_max_mm[1] : st.bbox_min_mm[1],
                    c & 4 ? st.bbox_max_mm[2] : st.bbox_min_mm[2]};
      const auto idx = g.to_index(m.apply(p));
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], std::floor(idx[std::size_t(a)]) - 2);
        hi[a] = std::max(hi[a], std::ceil(idx[std::size_t(a)]) + 2);
      }
    }
  }
  ImageGrid og = g;
  for (int a = 0; a < 3; ++a) og.size[std::size_t(a)] = std::size_t(hi[a] - lo[a] + 1);
  og.origin = g.to_physical(lo[0], lo[1], lo[2]);
  LabelVolume out(og);
  for (std::size_t k = 0; k < og.size[2]; ++k)
    for (std::size_t j = 0; j < og.size[1]; ++j)
      for (std::size_t i = 0; i < og.size[0]; ++i) {
        const auto p = og.to_physical(double(i), double(j), double(k));
        std::uint8_t lung = 0, other = 0;
        for (std::size_t h = 0; h < lungs.size(); ++h) {
          std::size_t lin;
          if (!g.nearest_voxel(lungs[h].map.apply_inverse(p), &lin)) continue;
          const auto v = start.data[lin];
          if (!v || host[v] != int(h)) continue;
          if (v == lungs[h].label) lung = v;
          else other = v;
        }
        out.data[og.linear(i, j, k)] = other ? other : lung;
      }
  return out;
}

}  // namespace lungmps::seg
