#include "segmentation/segment_lungs.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <deque>

#include "particles/error.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/lung_split.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps::seg {

namespace {

using Clock = std::chrono::steady_clock;

const long kFace[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};

struct Timer {
  SegmentResult& r;
  Clock::time_point t0 = Clock::now();
  void lap(const std::string& what) {
    const auto t1 = Clock::now();
    r.timings_s.push_back({what, std::chrono::duration<double>(t1 - t0).count()});
    t0 = t1;
  }
};

// Flood fill from seeds over voxels where allowed(lin) is true.
template <typename Allowed>
std::vector<std::size_t> flood(const ImageGrid& g, const std::vector<std::size_t>& seeds, Allowed allowed,
                               std::size_t max_voxels = SIZE_MAX) {
  std::vector<std::uint8_t> seen(g.voxel_count(), 0);
  std::vector<std::size_t> out, stack;
  for (auto s : seeds)
    if (allowed(s) && !seen[s]) {
      seen[s] = 1;
      stack.push_back(s);
    }
  const long nx = long(g.size[0]), ny = long(g.size[1]);
  while (!stack.empty()) {
    const std::size_t c = stack.back();
    stack.pop_back();
    out.push_back(c);
    if (out.size() > max_voxels) return out;
    const long i = long(c % g.size[0]), j = long((c / g.size[0]) % g.size[1]), k = long(c / (g.size[0] * g.size[1]));
    for (const auto& o : kFace) {
      const long a = i + o[0], b = j + o[1], cc = k + o[2];
      if (!g.inside(a, b, cc)) continue;
      const std::size_t n = std::size_t(a + nx * (b + ny * cc));
      if (seen[n] || !allowed(n)) continue;
      seen[n] = 1;
      stack.push_back(n);
    }
  }
  return out;
}

double ml(std::size_t voxels, const ImageGrid& g) { return double(voxels) * g.voxel_volume_mm3() / 1000.0; }

SegmentResult segment_lung_box(const CtVolume& ct, const LabelVolume& cand, const SegmentParams& p,
                               const std::optional<Vec3d>& tumor_seed_mm, const LabelVolume* tumor_mask, const InfoFn& info);

}  // namespace

SegmentParams read_segment_params(ConfigReader& r) {
  SegmentParams p;
  if (r.has("air_threshold_hu")) {
    p.air_threshold_hu = r.number(
        "air_threshold_hu", p.air_threshold_hu, Range::closed(-1000, 0),
        "lung/air below this (absent: -400 where the histogram's valley holds it, else half-way between the lung and tissue peaks)");
    p.auto_air_threshold = false;
  }
  if (r.has("outside_air_hu")) {
    p.outside_air_hu = r.number("outside_air_hu", p.outside_air_hu, Range::closed(-1100, -500),
                                "an air region with a median below this is not lung (absent: midway between the air and lung peaks)");
    p.auto_outside_air = false;
  }
  p.min_lung_ml = r.number("min_lung_ml", p.min_lung_ml, Range::closed(1, 5000));
  p.airway_start_hu = r.number("airway_start_hu", p.airway_start_hu, Range::closed(-1100, -500));
  p.airway_stop_hu = r.number("airway_stop_hu", p.airway_stop_hu, Range::closed(-1100, -500));
  p.airway_step_hu = r.number("airway_step_hu", p.airway_step_hu, Range::closed(1, 100));
  p.airway_max_ml = r.number("airway_max_ml", p.airway_max_ml, Range::closed(1, 2000));
  p.split_max_erosion_mm = r.number("split_max_erosion_mm", p.split_max_erosion_mm, Range::closed(0, 50),
                                    "joined lungs: deepest erosion tried to separate them");
  p.split_min_lr_mm = r.number("split_min_lr_mm", p.split_min_lr_mm, Range::closed(0, 300),
                               "joined lungs: the two cores must be this far apart left-right");
  p.closing_mm = r.number("closing_mm", p.closing_mm, Range::closed(0, 30), "closing radius for the hila");
  p.smoothing_radius = int(r.integer("smoothing_radius", p.smoothing_radius, 0, 5, "binary median radius, voxels"));
  p.tumor_low_hu = r.number("tumor_low_hu", p.tumor_low_hu, Range::closed(-1000, 500));
  p.tumor_high_hu = r.number("tumor_high_hu", p.tumor_high_hu, Range::closed(-500, 3000));
  p.tumor_hull_mm = r.number("tumor_hull_mm", p.tumor_hull_mm, Range::closed(0, 60));
  p.tumor_opening_mm = r.number("tumor_opening_mm", p.tumor_opening_mm, Range::closed(0, 20));
  p.tumor_auto_min_ml = r.number("tumor_auto_min_ml", p.tumor_auto_min_ml, Range::closed(0.01, 1000));
  p.tumor_auto_opening_mm = r.number("tumor_auto_opening_mm", p.tumor_auto_opening_mm, Range::closed(0, 20),
                                     "no seed: opening that separates a tumor from vessels");
  p.tumor_ball_step_mm = r.number("tumor_ball_step_mm", p.tumor_ball_step_mm, Range::closed(1, 20));
  p.tumor_ball_max_mm = r.number("tumor_ball_max_mm", p.tumor_ball_max_mm, Range::closed(5, 200));
  p.tumor_ball_saturation = r.number("tumor_ball_saturation", p.tumor_ball_saturation, Range::closed(0, 1),
                                     "seeded growth stops when the region grows this little relative to the ball");
  p.tumor_max_ml = r.number("tumor_max_ml", p.tumor_max_ml, Range::closed(1, 5000));
  if (p.airway_stop_hu < p.airway_start_hu) r.fail("airway_stop_hu", "must not be below airway_start_hu");
  if (p.tumor_high_hu <= p.tumor_low_hu) r.fail("tumor_high_hu", "must be above tumor_low_hu");
  return p;
}

Intensities estimate_intensities(const CtVolume& ct) {
  // Histogram in 10 HU bins over [-1100, 400) HU (values outside are counted in the end bins).
  constexpr double lo = -1100, w = 10;
  constexpr int nb = 150;
  std::vector<double> h(nb, 0);
  for (auto v : ct.data) h[std::size_t(std::clamp(int(std::floor((double(v) - lo) / w)), 0, nb - 1))] += 1;
  auto centre = [&](int b) { return lo + (b + 0.5) * w; };
  Intensities out;
  // Otsu: the cut that maximises the between-class variance.
  {
    double tot = 0, sum = 0;
    for (int b = 0; b < nb; ++b) {
      tot += h[b];
      sum += h[b] * centre(b);
    }
    double w0 = 0, s0 = 0, best = -1;
    int cut = nb / 2;
    for (int b = 0; b + 1 < nb; ++b) {
      w0 += h[b];
      s0 += h[b] * centre(b);
      const double w1 = tot - w0;
      if (w0 <= 0 || w1 <= 0) continue;
      const double m0 = s0 / w0, m1 = (sum - s0) / w1, between = w0 * w1 * (m0 - m1) * (m0 - m1);
      if (between > best) {
        best = between;
        cut = b;
      }
    }
    out.otsu_hu = lo + (cut + 1) * w;
    // The soft-tissue peak: the fullest bin between Otsu's cut and 200 HU.
    int tb = -1;
    for (int b = cut + 1; b < nb && centre(b) <= 200; ++b)
      if (tb < 0 || h[std::size_t(b)] > h[std::size_t(tb)]) tb = b;
    out.tissue_peak_hu = tb >= 0 ? centre(tb) : out.otsu_hu + 400;
  }
  // Peaks of the dark part, smoothed over +-30 HU: the lowest significant one is air when a
  // second, denser one (lung) lies at least 60 HU above it.
  const int top = std::clamp(int((out.otsu_hu - lo) / w), 1, nb);
  std::vector<double> sm(std::size_t(top), 0);
  for (int b = 0; b < top; ++b) {
    double a = 0, ws = 0;
    for (int d = -3; d <= 3; ++d) {
      const int c = b + d;
      if (c < 0 || c >= top) continue;
      const double k = std::exp(-0.5 * (d * d) / 2.25);
      a += k * h[std::size_t(c)];
      ws += k;
    }
    sm[std::size_t(b)] = a / ws;
  }
  const double hmax = *std::max_element(sm.begin(), sm.end());
  std::vector<int> peaks;
  for (int b = 0; b < top; ++b) {
    const double l = b > 0 ? sm[std::size_t(b - 1)] : -1, r = b + 1 < top ? sm[std::size_t(b + 1)] : -1;
    if (sm[std::size_t(b)] >= l && sm[std::size_t(b)] > r && sm[std::size_t(b)] >= 0.05 * hmax) peaks.push_back(b);
  }
  if (peaks.empty()) peaks.push_back(int(std::max_element(sm.begin(), sm.end()) - sm.begin()));
  const int air = peaks.front();
  int lung = -1;
  for (int b : peaks)
    if (centre(b) >= centre(air) + 60 && (lung < 0 || sm[std::size_t(b)] > sm[std::size_t(lung)])) lung = b;
  if (lung >= 0) {
    out.air_peak_found = out.lung_peak_found = true;
    out.air_peak_hu = centre(air);
    out.lung_peak_hu = centre(lung);
    out.outside_cut_hu = 0.5 * (out.air_peak_hu + out.lung_peak_hu);
  } else if (centre(air) < -920) {
    // One peak, as dark as air: the lung lies in its tail (a scan with much air around the body,
    // or emphysematous lungs). Regions within 50 HU of it are air.
    out.air_peak_found = true;
    out.air_peak_hu = centre(air);
    out.lung_peak_hu = centre(air) + 100;
    out.outside_cut_hu = centre(air) + 50;
  } else {
    // One peak, denser than air: lung only (a crop inside the body).
    out.lung_peak_found = true;
    out.lung_peak_hu = centre(air);
    out.air_peak_hu = std::min(-1000.0, out.lung_peak_hu - 100);
    out.outside_cut_hu = std::min(-950.0, out.lung_peak_hu - 100);
  }
  return out;
}

SegmentResult segment_thorax(const CtVolume& ct, const SegmentParams& p_in, const std::optional<Vec3d>& tumor_seed_mm,
                             const LabelVolume* tumor_mask, const InfoFn& info) {
  SegmentResult r;
  SegmentParams p = p_in;
  r.intensities = estimate_intensities(ct);
  {
    const auto& I = r.intensities;
    // The usual -400 HU where the histogram's valley holds it (at least 150 HU above the lung peak,
    // or the air peak when the lung has none, and below the tissue peak: every CT so far, and the value the label maps of sample_ct and the
    // shipped figures were made with); else half-way between the two peaks; Otsu's cut when the
    // lung shows no peak of its own (it lies in the air peak's tail).
    if (p.auto_air_threshold) {
      double t = -400;
      const double dark = I.lung_peak_found ? I.lung_peak_hu : I.air_peak_hu;
      if (!(t >= dark + 150 && t <= I.tissue_peak_hu - 150)) t = I.lung_peak_found ? 0.5 * (I.lung_peak_hu + I.tissue_peak_hu) : I.otsu_hu;
      p.air_threshold_hu = std::clamp(t, -700.0, -200.0);
    }
    if (p.auto_outside_air) p.outside_air_hu = I.outside_cut_hu;
    if (p.air_threshold_hu <= I.lung_peak_hu)
      throw NumericalError("no lungs found: the lung peak of the histogram (" + std::to_string(int(I.lung_peak_hu)) +
                           " HU) is not below the air threshold (" + std::to_string(int(p.air_threshold_hu)) +
                           " HU): is this a thorax CT in HU?");
    // The airway growing's thresholds follow the air peak (a clipped volume's air reads above -1000).
    if (I.air_peak_found && p.auto_outside_air && I.air_peak_hu > -1000.0 + 20) {
      r.airway_offset_hu = I.air_peak_hu - (-1000.0);
      p.airway_start_hu += r.airway_offset_hu;
      p.airway_stop_hu = std::min(p.airway_stop_hu + r.airway_offset_hu, I.outside_cut_hu + 0.5 * (I.lung_peak_hu - I.outside_cut_hu));
      p.airway_stop_hu = std::max(p.airway_stop_hu, p.airway_start_hu);
    }
    r.air_threshold_hu = p.air_threshold_hu;
    r.outside_air_hu = p.outside_air_hu;
    info("histogram: air peak " + std::to_string(int(I.air_peak_hu)) + " HU" + (I.air_peak_found ? "" : " (none seen)") + ", lung peak " +
         std::to_string(int(I.lung_peak_hu)) + " HU, tissue peak " + std::to_string(int(I.tissue_peak_hu)) + " HU, Otsu " +
         std::to_string(int(I.otsu_hu)) + " HU; air below " + std::to_string(int(p.air_threshold_hu)) +
         " HU, regions with a median below " + std::to_string(int(p.outside_air_hu)) + " HU are not lung");
  }
  Timer timer{r};
  const auto& g = ct.grid;
  const std::size_t n = g.voxel_count();
  int si_sign = 1;
  const int si_axis = g.image_axis_for(2, &si_sign);  // image axis closest to patient S

  // 1. Air regions, and which are lung. Outside air, the trachea alone and gas read near the air
  //    peak; lung parenchyma is denser: a region whose median is below the cut between the two
  //    peaks is not lung, wherever it lies (a crop may leave outside air touching no side, or
  //    cut through the lungs on every side). Regions that touch a side face (not the top or
  //    bottom) over more than half of it are outside air even when brighter (a noisy scan).
  LabelVolume air(g);
  for (std::size_t i = 0; i < n; ++i) air.data[i] = ct.data[i] < p.air_threshold_hu;
  auto cc = connected_components(air);
  const std::size_t ncomp = cc.sizes.size();
  const double min_vox_lung = p.min_lung_ml * 1000.0 / g.voxel_volume_mm3();
  std::size_t nbig = 0;
  while (nbig < ncomp && double(cc.sizes[nbig]) >= min_vox_lung) ++nbig;
  constexpr double hlo = -1100, hw = 10;
  const std::size_t nbins = std::size_t(std::max(1.0, std::ceil((p.air_threshold_hu - hlo) / hw)));
  std::vector<std::size_t> hist(nbig * nbins, 0);
  std::vector<std::array<std::size_t, 6>> face_touch(nbig, std::array<std::size_t, 6>{});
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const std::size_t lin = g.linear(i, j, k);
        const auto c = cc.labels.data[lin];
        if (!c || c > nbig) continue;
        const double b = std::floor((double(ct.data[lin]) - hlo) / hw);
        ++hist[(c - 1) * nbins + std::size_t(std::clamp(b, 0.0, double(nbins - 1)))];
        const std::size_t idx[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          if (a == si_axis) continue;
          if (idx[a] == 0) ++face_touch[c - 1][2 * a];
          if (idx[a] + 1 == g.size[a]) ++face_touch[c - 1][2 * a + 1];
        }
      }
  std::vector<std::uint32_t> lung_ids;
  int outside = 0, gas = 0;
  for (std::uint32_t c = 1; c <= nbig; ++c) {
    std::size_t acc = 0, b = 0;
    const std::size_t half = cc.sizes[c - 1] / 2;
    while (b + 1 < nbins && (acc += hist[(c - 1) * nbins + b]) <= half) ++b;
    const double median = hlo + (double(b) + 0.5) * hw;
    double side_frac = 0;
    for (int a = 0; a < 3; ++a) {
      if (a == si_axis) continue;
      const double face = double(g.voxel_count() / g.size[a]);
      side_frac = std::max({side_frac, double(face_touch[c - 1][2 * a]) / face, double(face_touch[c - 1][2 * a + 1]) / face});
    }
    if (median < p.outside_air_hu) {
      ++(side_frac > 0 ? outside : gas);
      continue;
    }
    if (side_frac > 0.5 && median < 0.5 * (p.outside_air_hu + r.intensities.lung_peak_hu)) {
      ++outside;
      continue;
    }
    lung_ids.push_back(c);
  }
  if (lung_ids.empty())
    throw NumericalError("no lungs found: no air region of at least " + std::to_string(p.min_lung_ml) +
                         " ml inside the body (is this a thorax CT in HU?)");
  if (lung_ids.size() > 2) lung_ids.resize(2);
  LabelVolume cand(g);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = cc.labels.data[i];
    cand.data[i] = c && (c == lung_ids[0] || (lung_ids.size() > 1 && c == lung_ids[1]));
  }
  info("air below " + std::to_string(int(p.air_threshold_hu)) + " HU: " + std::to_string(ncomp) + " regions, " + std::to_string(outside) +
       " outside the body, " + std::to_string(gas) + " gas inside, " + std::to_string(lung_ids.size()) + " lung region(s)");
  timer.lap("air_and_body");

  // Everything else works on the box around the lung regions (plus the largest radius used).
  const double rmax = std::max(p.closing_mm, p.tumor_hull_mm);
  std::array<long, 3> margin;
  for (int a = 0; a < 3; ++a) margin[a] = long(std::ceil(rmax / g.spacing[a])) + 2;
  const Box box = bounding_box(cand, margin);
  LabelVolume mask_c;
  if (tumor_mask) mask_c = crop(*tumor_mask, box);
  SegmentResult inner = segment_lung_box(crop(ct, box), crop(cand, box), p, tumor_seed_mm, tumor_mask ? &mask_c : nullptr, info);
  inner.timings_s.insert(inner.timings_s.begin(), r.timings_s.begin(), r.timings_s.end());
  inner.intensities = r.intensities;
  inner.air_threshold_hu = r.air_threshold_hu;
  inner.outside_air_hu = r.outside_air_hu;
  inner.airway_offset_hu = r.airway_offset_hu;
  LabelVolume full(g);
  paste(full, inner.labels, box);
  inner.labels = std::move(full);
  return inner;
}

namespace {

SegmentResult segment_lung_box(const CtVolume& ct, const LabelVolume& cand, const SegmentParams& p,
                               const std::optional<Vec3d>& tumor_seed_mm, const LabelVolume* tumor_mask, const InfoFn& info) {
  SegmentResult r;
  Timer timer{r};
  const auto& g = ct.grid;
  const std::size_t n = g.voxel_count();
  int si_sign = 1;
  const int si_axis = g.image_axis_for(2, &si_sign);

  // 2. Airways: a seed in the trachea (the most superior slice of the lung regions, the darkest
  //    voxel nearest the LR midline), then adaptive region growing.
  std::vector<std::size_t> airway;
  {
    std::vector<std::size_t> top;
    const long ns = long(g.size[si_axis]);
    for (long t = 0; t < ns && top.empty(); ++t) {
      const std::size_t s = std::size_t(si_sign > 0 ? ns - 1 - t : t);
      for (std::size_t k = 0; k < g.size[2]; ++k)
        for (std::size_t j = 0; j < g.size[1]; ++j)
          for (std::size_t i = 0; i < g.size[0]; ++i) {
            const std::size_t idx[3] = {i, j, k};
            if (idx[si_axis] != s) continue;
            const std::size_t lin = g.linear(i, j, k);
            if (cand.data[lin] && ct.data[lin] < p.airway_start_hu + 60) top.push_back(lin);
          }
    }
    // The trachea sits near the LR middle of the lung regions.
    double xmid = 0;
    {
      double lo = 1e300, hi = -1e300;
      for (std::size_t k = 0; k < g.size[2]; k += 2)
        for (std::size_t j = 0; j < g.size[1]; j += 2)
          for (std::size_t i = 0; i < g.size[0]; i += 2)
            if (cand.data[g.linear(i, j, k)]) {
              const double x = g.to_physical(double(i), double(j), double(k))[0];
              lo = std::min(lo, x);
              hi = std::max(hi, x);
            }
      xmid = 0.5 * (lo + hi);
    }
    std::size_t seed = SIZE_MAX;
    double best = 1e300;
    for (auto lin : top) {
      const std::size_t i = lin % g.size[0], j = (lin / g.size[0]) % g.size[1], k = lin / (g.size[0] * g.size[1]);
      const double d = std::fabs(g.to_physical(double(i), double(j), double(k))[0] - xmid);
      if (d < best) {
        best = d;
        seed = lin;
      }
    }
    if (seed != SIZE_MAX && best < 40) {
      const std::size_t i = seed % g.size[0], j = (seed / g.size[0]) % g.size[1], k = seed / (g.size[0] * g.size[1]);
      r.trachea_seed_mm = g.to_physical(double(i), double(j), double(k));
      const std::size_t max_vox = std::size_t(p.airway_max_ml * 1000.0 / g.voxel_volume_mm3());
      std::vector<std::size_t> prev;
      double used = 0;
      for (double t = p.airway_start_hu; t <= p.airway_stop_hu + 1e-9; t += p.airway_step_hu) {
        auto reg = flood(
            g, {seed}, [&](std::size_t l) { return cand.data[l] && ct.data[l] < t; }, max_vox);
        // A jump to more than twice the previous volume, or past the cap, is a leak into the lung.
        if (reg.size() > max_vox || (prev.size() > 50 && reg.size() > 2 * prev.size())) break;
        prev.swap(reg);
        used = t;
      }
      airway.swap(prev);
      r.airway_threshold_hu = used;
      info("airways: seed at (" + std::to_string(int(r.trachea_seed_mm[0])) + ", " + std::to_string(int(r.trachea_seed_mm[1])) + ", " +
           std::to_string(int(r.trachea_seed_mm[2])) + ") mm, threshold " + std::to_string(int(used)) + " HU, " +
           std::to_string(ml(airway.size(), g)) + " ml");
    } else {
      r.notes.push_back("no trachea found in the top slices: no airway label");
    }
  }
  LabelVolume airway_mask(g);
  for (auto l : airway) airway_mask.data[l] = 1;
  timer.lap("airways");

  // 3. Lungs without airways; left/right from the patient x axis of the component centroids.
  LabelVolume lungs(g);
  for (std::size_t i = 0; i < n; ++i) lungs.data[i] = cand.data[i] && !airway_mask.data[i];
  r.labels = LabelVolume(g);
  auto lc = connected_components(lungs);
  const double min_vox = p.min_lung_ml * 1000.0 / g.voxel_volume_mm3();
  const bool two = lc.sizes.size() >= 2 && double(lc.sizes[1]) >= min_vox && lc.sizes[1] * 8 >= lc.sizes[0];
  LabelVolume side(g);
  if (two) {
    const auto c1 = centroid_of(lc.labels, 1), c2 = centroid_of(lc.labels, 2);
    const std::uint8_t l1 = c1[0] < c2[0] ? 1 : 2;  // LPS: smaller x is the patient's right
    for (std::size_t i = 0; i < n; ++i) {
      if (lc.labels.data[i] == 1) side.data[i] = l1;
      else if (lc.labels.data[i] == 2) side.data[i] = std::uint8_t(3 - l1);
    }
  } else {
    // One region: the lungs touch (anterior/posterior junction). Erode until two cores appear,
    // then grow them back geodesically inside the region.
    LabelVolume main(g);
    for (std::size_t i = 0; i < n; ++i) main.data[i] = lc.labels.data[i] == 1;
    double depth = 0;
    const bool split = split_joined_lungs(main, p.split_max_erosion_mm, p.split_min_lr_mm, side, &depth);
    if (split) {
      r.lungs_were_joined = true;
      info("lungs touch: split after eroding " + std::to_string(depth) + " mm");
    }
    if (!split) {
      // A single lung (e.g. a crop of one side): its side from its position in the body. Both
      // lungs unsplit straddle the trachea: refused rather than written as one lung.
      const auto c1 = centroid_of(lc.labels, 1);
      if (!airway.empty()) {
        std::size_t left = 0, right = 0;
        for (std::size_t k = 0; k < g.size[2]; ++k)
          for (std::size_t j = 0; j < g.size[1]; ++j)
            for (std::size_t i = 0; i < g.size[0]; ++i)
              if (lc.labels.data[g.linear(i, j, k)] == 1)
                ++(g.to_physical(double(i), double(j), double(k))[0] < r.trachea_seed_mm[0] ? right : left);
        if (std::min(left, right) * 4 >= left + right)
          throw NumericalError("the lungs could not be split: one air region of " + std::to_string(ml(left + right, g)) +
                               " ml lies on both sides of the trachea (x " + std::to_string(r.trachea_seed_mm[0]) +
                               " mm) and no erosion up to split_max_erosion_mm (" + std::to_string(p.split_max_erosion_mm) +
                               " mm) separates it");
      }
      const std::uint8_t l = c1[0] < 0 ? 1 : 2;
      for (std::size_t i = 0; i < n; ++i) side.data[i] = lc.labels.data[i] == 1 ? l : 0;
      r.notes.push_back(std::string("one lung region only, taken as the ") + (l == 1 ? "right" : "left") + " lung from its position (x " +
                        std::to_string(c1[0]) + " mm)");
    }
  }
  timer.lap("left_right");

  // 4. Per lung: fill holes (vessels, nodules), close at the hila, smooth lightly.
  LabelVolume hull_all(g);
  std::vector<LabelVolume> filled(3);
  for (std::uint8_t l = 1; l <= 2; ++l) {
    LabelVolume m(g);
    std::size_t cnt = 0;
    for (std::size_t i = 0; i < n; ++i) cnt += (m.data[i] = side.data[i] == l);
    if (!cnt) continue;
    std::array<long, 3> mg;
    for (int a = 0; a < 3; ++a) mg[a] = long(std::ceil(p.closing_mm / g.spacing[a])) + 2;
    const Box lb = bounding_box(m, mg);
    auto mc = fill_holes(closing(fill_holes(crop(m, lb)), p.closing_mm));
    if (p.smoothing_radius > 0) mc = binary_median(mc, p.smoothing_radius);
    filled[l] = LabelVolume(g);
    paste(filled[l], mc, lb);
  }
  for (std::uint8_t l = 1; l <= 2; ++l) {
    if (filled[l].data.empty()) continue;
    for (std::size_t i = 0; i < n; ++i)
      if (filled[l].data[i] && !airway_mask.data[i] && r.labels.data[i] == 0) r.labels.data[i] = l;
  }
  for (auto lidx : airway) r.labels.data[lidx] = 3;
  timer.lap("fill_and_smooth");

  // 5. Tumor.
  LabelVolume tumor(g);
  std::size_t tumor_vox = 0;
  const std::size_t tumor_max = std::size_t(p.tumor_max_ml * 1000.0 / g.voxel_volume_mm3());
  if (tumor_mask) {
    for (std::size_t i = 0; i < n; ++i) tumor_vox += (tumor.data[i] = tumor_mask->data[i] != 0);
    r.tumor_method = "mask";
    if (!tumor_vox) throw InputError("--tumor-mask: the mask is empty in the CT frame");
  } else {
    // The lung hull: each lung closed with a large radius and filled slice by slice, so that a
    // mass at the hilum or the chest wall is inside it, while the mediastinum and wall are not.
    LabelVolume hull(g);
    for (std::uint8_t l = 1; l <= 2; ++l) {
      if (filled[l].data.empty()) continue;
      std::array<long, 3> mg;
      for (int a = 0; a < 3; ++a) mg[a] = long(std::ceil(p.tumor_hull_mm / g.spacing[a])) + 2;
      const Box lb = bounding_box(filled[l], mg);
      LabelVolume h(g);
      paste(h, fill_holes_2d(closing(crop(filled[l], lb), p.tumor_hull_mm), si_axis), lb);
      for (std::size_t i = 0; i < n; ++i) hull.data[i] |= h.data[i];
    }
    auto soft = [&](std::size_t l) {
      return hull.data[l] && ct.data[l] >= p.tumor_low_hu && ct.data[l] <= p.tumor_high_hu && !airway_mask.data[l];
    };
    if (tumor_seed_mm) {
      const auto idx = g.to_index(*tumor_seed_mm);
      const long a = std::lround(idx[0]), b = std::lround(idx[1]), c = std::lround(idx[2]);
      auto where = "(" + std::to_string((*tumor_seed_mm)[0]) + ", " + std::to_string((*tumor_seed_mm)[1]) + ", " +
                   std::to_string((*tumor_seed_mm)[2]) + ") mm";
      if (!g.inside(a, b, c)) throw InputError("--tumor-seed " + where + " is outside the image");
      std::size_t s = g.linear(std::size_t(a), std::size_t(b), std::size_t(c));
      if (!hull.data[s]) throw InputError("--tumor-seed " + where + " is outside the lungs");
      if (!soft(s)) {
        // Snap to the nearest soft-tissue voxel within 5 mm.
        double best = 1e300;
        std::size_t bs = SIZE_MAX;
        const long R = 3;
        for (long dk = -R; dk <= R; ++dk)
          for (long dj = -R; dj <= R; ++dj)
            for (long di = -R; di <= R; ++di) {
              if (!g.inside(a + di, b + dj, c + dk)) continue;
              const std::size_t l = g.linear(std::size_t(a + di), std::size_t(b + dj), std::size_t(c + dk));
              const double d2 = std::pow(di * g.spacing[0], 2) + std::pow(dj * g.spacing[1], 2) + std::pow(dk * g.spacing[2], 2);
              if (soft(l) && d2 < best && d2 <= 25.0) {
                best = d2;
                bs = l;
              }
            }
        if (bs == SIZE_MAX)
          throw InputError("--tumor-seed " + where + " is not in soft tissue (" + std::to_string(ct.data[s]) + " HU; the tumor range is " +
                           std::to_string(int(p.tumor_low_hu)) + ".." + std::to_string(int(p.tumor_high_hu)) + " HU)");
        s = bs;
      }
      // Grow inside a ball around the seed whose radius increases until the region stops growing
      // like a solid (the mass is inside; what still grows are vessels and contact surfaces).
      const Vec3d sp = *tumor_seed_mm;
      std::vector<std::size_t> reg, prev;
      double chosen_r = 0, best_ratio = 1e300;
      std::vector<std::size_t> best;
      for (double R = p.tumor_ball_step_mm; R <= p.tumor_ball_max_mm + 1e-9; R += p.tumor_ball_step_mm) {
        const double R2 = R * R;
        reg = flood(
            g, {s},
            [&](std::size_t l) {
              if (!soft(l)) return false;
              const std::size_t i = l % g.size[0], j = (l / g.size[0]) % g.size[1], k = l / (g.size[0] * g.size[1]);
              const auto q = g.to_physical(double(i), double(j), double(k));
              const double d2 = (q[0] - sp[0]) * (q[0] - sp[0]) + (q[1] - sp[1]) * (q[1] - sp[1]) + (q[2] - sp[2]) * (q[2] - sp[2]);
              return d2 <= R2;
            },
            tumor_max);
        if (reg.size() > tumor_max) break;
        if (!prev.empty()) {
          // Growth of the volume relative to a ball's growth: 1 while the ball is filled, -> 0 once the
          // region is enclosed by air.
          const double ball_ratio = std::pow(R / (R - p.tumor_ball_step_mm), 3) - 1;
          const double ratio = (double(reg.size()) / double(prev.size()) - 1) / ball_ratio;
          if (ratio < best_ratio) {
            best_ratio = ratio;
            best = prev;
            chosen_r = R - p.tumor_ball_step_mm;
          }
          if (ratio < p.tumor_ball_saturation) break;
        }
        prev = reg;
      }
      if (best.empty()) best = prev.empty() ? reg : prev;
      LabelVolume m(g);
      for (auto l : best) m.data[l] = 1;
      // Open to cut vessel and wall connections, then keep the part that holds the seed.
      auto o = opening(m, p.tumor_opening_mm);
      auto keep = flood(g, {s}, [&](std::size_t l) { return o.data[l] != 0; });
      if (keep.empty()) keep = best;  // a tumor smaller than the opening: keep the grown region
      if (keep.size() > tumor_max)
        throw NumericalError("tumor grown from --tumor-seed " + where + " leaks: more than " + std::to_string(p.tumor_max_ml) +
                             " ml (raise tumor_low_hu or lower tumor_hull_mm)");
      for (auto l : keep) tumor.data[l] = 1;
      tumor_vox = keep.size();
      info("tumor from seed: ball radius " + std::to_string(chosen_r) + " mm (growth ratio " + std::to_string(best_ratio) + ")");
      r.tumor_method = "seed";
    } else {
      // Soft tissue enclosed by lung: holes of the air lung mask inside the filled lungs.
      LabelVolume enclosed(g);
      for (std::size_t i = 0; i < n; ++i)
        enclosed.data[i] = (r.labels.data[i] == 1 || r.labels.data[i] == 2) && !lungs.data[i] && ct.data[i] >= p.air_threshold_hu;
      auto o = opening(enclosed, p.tumor_auto_opening_mm);
      auto ec = connected_components(o);
      const double min_vox_t = p.tumor_auto_min_ml * 1000.0 / g.voxel_volume_mm3();
      for (std::size_t c = 0; c < ec.sizes.size(); ++c) {
        if (double(ec.sizes[c]) < min_vox_t) break;
        for (std::size_t i = 0; i < n; ++i)
          if (ec.labels.data[i] == c + 1) {
            tumor.data[i] = 1;
            ++tumor_vox;
          }
      }
      // Back to the soft-tissue boundary (opening rounds it off).
      if (tumor_vox) {
        auto grown = dilate(tumor, p.tumor_auto_opening_mm + g.spacing[0]);
        tumor_vox = 0;
        for (std::size_t i = 0; i < n; ++i) {
          tumor.data[i] = grown.data[i] && enclosed.data[i];
          tumor_vox += tumor.data[i];
        }
      }
      r.tumor_method = tumor_vox ? "enclosed" : "none";
    }
  }
  if (tumor_vox) {
    for (std::size_t i = 0; i < n; ++i)
      if (tumor.data[i]) r.labels.data[i] = 4;
    r.tumor_found = true;
    info("tumor (" + r.tumor_method + "): " + std::to_string(ml(tumor_vox, g)) + " ml");
  } else {
    r.tumor_method = "none";
    r.notes.push_back("no tumor: no seed or mask was given and no soft tissue enclosed by lung is large enough");
  }
  timer.lap("tumor");
  return r;
}

}  // namespace

}  // namespace lungmps::seg
