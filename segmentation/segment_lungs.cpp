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
#include "segmentation/segment_internal.hpp"

namespace lungmps::seg {

using namespace segment_detail;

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

}  // namespace lungmps::seg
