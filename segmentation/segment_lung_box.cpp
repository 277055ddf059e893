// The lung segmentation inside the lungs' box (segmentation/segment_internal.hpp): the two lungs
// told apart and split where they touch, closed, the airways taken out, the tumor grown from its
// seed or taken from its mask.
#include <algorithm>
#include <array>
#include <cmath>
#include <deque>

#include "particles/error.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/lung_split.hpp"
#include "segmentation/morphology.hpp"
#include "segmentation/segment_internal.hpp"

namespace lungmps::seg::segment_detail {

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

}  // namespace lungmps::seg::segment_detail
