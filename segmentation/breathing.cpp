// The population breathing model (segmentation/breathing.hpp).
#include "segmentation/breathing.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/voxelize.hpp"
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
  m.kinematics =
      r.choice("kinematics", m.kinematics, {"columns", "affine"},
               "columns: each axis's strain carried along the lung's lines from the wall that holds them; affine: each lung's map");
  m.compliance = r.choice("compliance", m.compliance, {"ct", "uniform"},
                          "columns: ct, each voxel's length by its regional compliance from the start CT (where one is given); uniform");
  m.tlc_air_fraction = r.number("tlc_air_fraction", m.tlc_air_fraction, Range::closed(0.6, 0.99),
                                "the air fraction every region reaches at total lung capacity (the compliance's g_max)");
  m.compliance_scale_mm = r.number("compliance_scale_mm", m.compliance_scale_mm, Range::closed(0, 200),
                                   "the size of the region whose mean air fraction sets a voxel's compliance (0: the voxel's own)");
  m.volume_share = r.choice("volume_share", m.volume_share, {"volume", "compliance"},
                            "a volume change shared between the lungs by their volume (the same ratio), or by volume times mean "
                            "regional compliance (one pleural pressure swing; with a CT and compliance ct)");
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

std::array<double, 3> lung_mean_compliance(const LabelVolume& start, const Volume<float>& compliance) {
  std::array<double, 3> sum{0, 0, 0}, n{0, 0, 0};
  for (std::size_t lin = 0; lin < start.data.size(); ++lin)
    if (const auto l = start.data[lin]; l == 1 || l == 2) sum[l] += compliance.data[lin], n[l] += 1;
  for (int l = 1; l < 3; ++l) sum[std::size_t(l)] = n[std::size_t(l)] > 0 ? sum[std::size_t(l)] / n[std::size_t(l)] : 0;
  return sum;
}

std::vector<LungBreathing> breathing_maps(const LabelVolume& start, const BreathingAmplitude& amp, const BreathingModel& model,
                                          double superior_z, const std::string& source, const std::array<double, 3>* mean_compliance) {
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
  double weighted_ml = 0;  // sum_k w_k V_k
  if (mean_compliance)
    for (const auto& b : out) weighted_ml += (*mean_compliance)[b.label] * b.start_ml;
  for (auto& b : out) {
    double log_r = 0;
    if (amp.kind == "volume_change_ml") {
      log_r = mean_compliance && weighted_ml > 0 ? std::log1p(amp.value * (*mean_compliance)[b.label] / weighted_ml)
                                                 : std::log1p(amp.value / total_ml);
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

namespace {

// Each label's lung (an index into lungs): its own, or the lung whose centroid is nearest the
// label's; -1 for labels absent.
std::vector<int> label_hosts(const std::vector<LabelStats>& stats, const std::vector<LungBreathing>& lungs) {
  std::vector<int> host(256, -1);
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
  return host;
}

}  // namespace

LabelVolume carry_labels(const LabelVolume& start, const std::vector<LungBreathing>& lungs) {
  const auto& g = start.grid;
  const auto stats = all_label_stats(start);
  const auto host = label_hosts(stats, lungs);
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

namespace {

// The mean of v over the voxels where m > 0 in a box of (2 r_a + 1) voxels along each axis a, by
// running sums along each axis in turn (separable; the box is cut at the grid's edges).
Volume<float> masked_box_mean(const Volume<float>& v, const Volume<float>& m, const long r[3]) {
  const auto& g = v.grid;
  Volume<float> num = v, den = m;
  for (std::size_t lin = 0; lin < num.data.size(); ++lin) num.data[lin] *= m.data[lin];
  const long n[3] = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
  for (int ax = 0; ax < 3; ++ax) {
    if (r[ax] <= 0) continue;
    const int o1 = (ax + 1) % 3, o2 = (ax + 2) % 3;
    std::vector<double> cn(std::size_t(n[ax]) + 1), cd(std::size_t(n[ax]) + 1);
    for (long p = 0; p < n[o1]; ++p)
      for (long q = 0; q < n[o2]; ++q) {
        auto at = [&](long t) {
          long idx[3];
          idx[ax] = t, idx[o1] = p, idx[o2] = q;
          return g.linear(std::size_t(idx[0]), std::size_t(idx[1]), std::size_t(idx[2]));
        };
        for (long t = 0; t < n[ax]; ++t) {
          cn[std::size_t(t) + 1] = cn[std::size_t(t)] + num.data[at(t)];
          cd[std::size_t(t) + 1] = cd[std::size_t(t)] + den.data[at(t)];
        }
        for (long t = 0; t < n[ax]; ++t) {
          const long lo = std::max(0L, t - r[ax]), hi = std::min(n[ax], t + r[ax] + 1);
          num.data[at(t)] = float(cn[std::size_t(hi)] - cn[std::size_t(lo)]);
          den.data[at(t)] = float(cd[std::size_t(hi)] - cd[std::size_t(lo)]);
        }
      }
  }
  for (std::size_t lin = 0; lin < num.data.size(); ++lin) num.data[lin] = den.data[lin] > 0 ? num.data[lin] / den.data[lin] : 0.f;
  return num;
}

}  // namespace

Volume<float> regional_compliance(const LabelVolume& start, const CtVolume& ct, const BreathingModel& model, const std::string& source) {
  const auto& g = start.grid;
  const double gmax = model.tlc_air_fraction / (1 - model.tlc_air_fraction);
  // Each lung voxel's air fraction (the CT at its centre), parenchyma only (F >= 0.5; beyond F_TLC
  // taken as F_TLC), then its regional mean over the parenchyma within compliance_scale_mm.
  Volume<float> F(g, 0.f), paren(g, 0.f);
  std::size_t outside = 0, lungs = 0, voxels[3] = {0, 0, 0};
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto v = start.at(i, j, k);
        if (v != 1 && v != 2) continue;
        ++lungs, ++voxels[v];
        std::size_t lin;
        if (!ct.grid.nearest_voxel(g.to_physical(double(i), double(j), double(k)), &lin)) {
          ++outside;
          continue;
        }
        const double f = -double(ct.data[lin]) / 1000.0;
        if (f < 0.5) continue;  // tissue: vessels, airway walls
        const auto o = g.linear(i, j, k);
        F.data[o] = float(std::min(f, model.tlc_air_fraction));
        paren.data[o] = 1.f;
      }
  if (outside * 20 > lungs) throw InputError(source + ": " + std::to_string(outside) + " lung voxels lie outside the CT (another frame?)");
  long r[3];
  for (int a = 0; a < 3; ++a) r[a] = long(std::floor(0.5 * model.compliance_scale_mm / g.spacing[std::size_t(a)]));
  const auto Fr = model.compliance_scale_mm > 0 ? masked_box_mean(F, paren, r) : F;
  Volume<float> w(g, 0.f);
  std::size_t n[3] = {0, 0, 0};
  for (std::size_t lin = 0; lin < w.data.size(); ++lin) {
    const auto v = start.data[lin];
    if ((v != 1 && v != 2) || !paren.data[lin]) continue;  // a vessel adds no length
    const double gas = Fr.data[lin] / (1 - Fr.data[lin]);
    w.data[lin] = float(std::max(0.0, (gmax - gas) / (1 + gas)));
    n[v] += w.data[lin] > 0;
  }
  for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
    if (voxels[l] && !n[l])
      throw InputError(source + ": " + label_key(l) + " holds no parenchyma below total lung capacity (HU between " +
                       format_number(-1000 * model.tlc_air_fraction) + " and -500): is it the start CT of these labels?");
  }
  return w;
}

VectorVolume breathing_field(const LabelVolume& start, const std::vector<LungBreathing>& lungs, const BreathingModel& model,
                             double superior_z, const Volume<float>* compliance) {
  const auto& g = start.grid;
  const auto host = label_hosts(all_label_stats(start), lungs);
  const auto mean_w = compliance ? lung_mean_compliance(start, *compliance) : std::array<double, 3>{0, 0, 0};
  VectorVolume u(g, {0.f, 0.f, 0.f});
  std::vector<char> set(g.voxel_count(), 0);
  const long n[3] = {long(g.size[0]), long(g.size[1]), long(g.size[2])};
  for (std::size_t h = 0; h < lungs.size(); ++h) {
    const auto& b = lungs[h];
    for (std::size_t lin = 0; lin < g.voxel_count(); ++lin) set[lin] |= host[start.data[lin]] == int(h) && start.data[lin] ? 1 : 0;
    if (model.kinematics == "affine") {
      for (std::size_t k = 0; k < g.size[2]; ++k)
        for (std::size_t j = 0; j < g.size[1]; ++j)
          for (std::size_t i = 0; i < g.size[0]; ++i) {
            const auto v = start.at(i, j, k);
            if (!v || host[v] != int(h)) continue;
            const auto p = g.to_physical(double(i), double(j), double(k));
            const auto q = b.map.apply(p);
            u.at(i, j, k) = {float(q[0] - p[0]), float(q[1] - p[1]), float(q[2] - p[2])};
          }
      continue;
    }
    // Each lung voxel's weight: its regional compliance over the lung's mean (1 without a CT).
    const double wmean = compliance && mean_w[b.label] > 0 ? mean_w[b.label] : 1;
    auto weight = [&](std::size_t lin) { return compliance ? double(compliance->data[lin]) / wmean : 1.0; };
    // The side of each patient axis that holds the lines: medial (label 1, the right lung, lies at
    // smaller x in LPS, so its medial side is +x), posterior (+y), superior.
    const double towards[3] = {b.label == 1 ? 1.0 : -1.0, 1.0, superior_z > 0 ? 1.0 : -1.0};
    for (int a = 0; a < 3; ++a) {
      int sign = 1;
      const int ax = g.image_axis_for(a, &sign);
      const double strain = b.stretch[std::size_t(a)] - 1, len = g.spacing[std::size_t(ax)];
      const bool from_top = towards[a] * sign > 0;  // the holding side lies at the line's largest index
      const int o1 = (ax + 1) % 3, o2 = (ax + 2) % 3;
      for (long p = 0; p < n[o1]; ++p)
        for (long q = 0; q < n[o2]; ++q) {
          double before = 0;  // lung length passed on this line (mm, weighted)
          double first_half = 0;
          bool started = false;
          for (long t = 0; t < n[ax]; ++t) {
            long idx[3];
            idx[ax] = from_top ? n[ax] - 1 - t : t;
            idx[o1] = p;
            idx[o2] = q;
            const auto lin = g.linear(std::size_t(idx[0]), std::size_t(idx[1]), std::size_t(idx[2]));
            const auto v = start.data[lin];
            if (!v || host[v] != int(h)) continue;
            const double own = v == b.label ? len * weight(lin) : 0;
            // From the first lung voxel's centre: L = (length before) + (half its own) - (half the first's).
            const double L = started ? std::max(0.0, before + 0.5 * own - first_half) : 0.0;
            if (v == b.label && !started) started = true, first_half = 0.5 * own;
            before += own;
            u.data[lin][std::size_t(a)] = float(-strain * L * towards[a]);
          }
        }
    }
  }
  // Three voxels beyond: each unset voxel beside a set one takes the mean of its set neighbours.
  for (int pass = 0; pass < 3; ++pass) {
    std::vector<std::size_t> now;
    std::vector<std::array<float, 3>> val;
    for (long k = 0; k < n[2]; ++k)
      for (long j = 0; j < n[1]; ++j)
        for (long i = 0; i < n[0]; ++i) {
          const auto lin = g.linear(std::size_t(i), std::size_t(j), std::size_t(k));
          if (set[lin]) continue;
          std::array<double, 3> sum{0, 0, 0};
          int c = 0;
          static const int d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
          for (const auto& e : d) {
            if (!g.inside(i + e[0], j + e[1], k + e[2])) continue;
            const auto nl = g.linear(std::size_t(i + e[0]), std::size_t(j + e[1]), std::size_t(k + e[2]));
            if (!set[nl]) continue;
            for (int a = 0; a < 3; ++a) sum[std::size_t(a)] += u.data[nl][std::size_t(a)];
            ++c;
          }
          if (!c) continue;
          now.push_back(lin);
          val.push_back({float(sum[0] / c), float(sum[1] / c), float(sum[2] / c)});
        }
    for (std::size_t q = 0; q < now.size(); ++q) {
      u.data[now[q]] = val[q];
      set[now[q]] = 1;
    }
  }
  return u;
}

LabelVolume carry_labels_by_field(const LabelVolume& start, const VectorVolume& u) {
  const auto& g = start.grid;
  // The output grid: the start's, grown along each image axis by the field's largest reach on it.
  double reach[3] = {0, 0, 0};
  for (const auto& v : u.data)
    for (int ax = 0; ax < 3; ++ax) {
      const double along = g.direction[0 * 3 + std::size_t(ax)] * v[0] + g.direction[1 * 3 + std::size_t(ax)] * v[1] +
                           g.direction[2 * 3 + std::size_t(ax)] * v[2];
      reach[ax] = std::max(reach[ax], std::fabs(along) / g.spacing[std::size_t(ax)]);
    }
  ImageGrid og = g;
  long pad[3];
  for (int ax = 0; ax < 3; ++ax) {
    pad[ax] = long(std::ceil(reach[ax])) + 2;
    og.size[std::size_t(ax)] = g.size[std::size_t(ax)] + std::size_t(2 * pad[ax]);
  }
  og.origin = g.to_physical(double(-pad[0]), double(-pad[1]), double(-pad[2]));
  LabelVolume out(og);
  // Forward: each start voxel's eight sub-voxel points carried to x + u(x) mark the voxel they land in
  // (no holes below a local stretch of 2; a label other than a lung wins over a lung, as in carry_labels).
  auto lung = [](std::uint8_t v) { return v == 1 || v == 2; };
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto v = start.at(i, j, k);
        if (!v) continue;
        for (int c = 0; c < 8; ++c) {
          const auto x =
              g.to_physical(double(i) + (c & 1 ? 0.25 : -0.25), double(j) + (c & 2 ? 0.25 : -0.25), double(k) + (c & 4 ? 0.25 : -0.25));
          const auto d = sample_vector(u, x);
          std::size_t lin;
          if (!og.nearest_voxel({x[0] + d[0], x[1] + d[1], x[2] + d[2]}, &lin)) continue;
          auto& o = out.data[lin];
          if (!o || (lung(o) && !lung(v))) o = v;
        }
      }
  return out;
}

}  // namespace lungmps::seg
