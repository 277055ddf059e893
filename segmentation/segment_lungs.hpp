#pragma once
// Classical thorax CT segmentation: lungs (split left/right), airways (trachea and main
// bronchi) and a tumor. Label values: 0 background, 1 right lung, 2 left lung, 3 airways, 4 tumor.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "particles/grid.hpp"

namespace lungmps::seg {

struct SegmentParams {
  // The two thresholds come from the volume's own histogram (estimate_intensities) unless the
  // parameter file sets them (auto_* false once read from a file).
  double air_threshold_hu = -400;  // air / lung parenchyma below this (auto: -400 where the histogram's
                                   // valley holds it, else half-way between the lung and tissue peaks,
                                   // or Otsu's cut when the lung shows no peak)
  double outside_air_hu = -950;    // an air region whose median is below this is air outside the
                                   // body or gas, not lung (auto: midway between the air and lung peaks)
  bool auto_air_threshold = true, auto_outside_air = true;
  double min_lung_ml = 50;        // smaller air regions are not lung
  double airway_start_hu = -990;  // adaptive airway growing: first threshold
  double airway_stop_hu = -850;   // ... last threshold tried
  double airway_step_hu = 10;
  double airway_max_ml = 250;        // growing stops before the airway exceeds this
  double split_max_erosion_mm = 15;  // joined lungs: erode at most this deep to separate them
  double split_min_lr_mm = 60;       // ... into two cores at least this far apart left-right
  double closing_mm = 5;             // closing radius that brings vessels at the hila into the lung
  int smoothing_radius = 1;          // binary median radius in voxels (0: off)
  double tumor_low_hu = -350;        // soft tissue range grown from a tumor seed
  double tumor_high_hu = 250;
  double tumor_hull_mm = 30;            // the tumor grows within the lung closed by this radius
  double tumor_opening_mm = 2.5;        // cuts the tumor from vessels and the chest wall
  double tumor_auto_min_ml = 3;         // no seed: enclosed soft tissue at least this big is a tumor
  double tumor_auto_opening_mm = 5;     // ... after an opening that removes vessels
  double tumor_ball_step_mm = 5;        // seeded growth: the ball around the seed grows by this
  double tumor_ball_max_mm = 60;        // ... up to this radius
  double tumor_ball_saturation = 0.15;  // ... and stops when the region grows this little relative to the ball
  double tumor_max_ml = 400;            // a grown tumor larger than this has leaked
};

// What the histogram says: the threshold between the dark (air, lung) and the bright (tissue)
// voxels (Otsu), the air peak (outside air, trachea; the clip value of a clipped volume) and the
// lung parenchyma peak, and the cut between the two used to tell air from lung.
struct Intensities {
  double otsu_hu = 0;
  double tissue_peak_hu = 0;  // the fullest bin above Otsu's cut (up to 200 HU)
  double air_peak_hu = 0, lung_peak_hu = 0;
  bool lung_peak_found = false;  // false: the lung lies in the air peak's tail (lung_peak_hu a guess)
  bool air_peak_found = false;   // false: the dark voxels show one peak, denser than air (lung only)
  double outside_cut_hu = 0;
};
Intensities estimate_intensities(const CtVolume& ct);

struct SegmentResult {
  Intensities intensities;
  double air_threshold_hu = 0, outside_air_hu = 0;  // the values used
  double airway_offset_hu = 0;                      // the airway thresholds were shifted by this (air peak - (-1000))
  LabelVolume labels;
  bool tumor_found = false;
  std::string tumor_method;        // "seed", "mask", "enclosed", "none"
  double airway_threshold_hu = 0;  // threshold the adaptive airway growing settled on
  Vec3d trachea_seed_mm{0, 0, 0};
  bool lungs_were_joined = false;  // left and right touched and were split
  std::vector<std::string> notes;
  std::vector<std::pair<std::string, double>> timings_s;
};

// The stage's parameter file (lungmps-segment --params): every key typed and range-checked.
SegmentParams read_segment_params(ConfigReader& r);

using InfoFn = std::function<void(const std::string&)>;

// tumor_seed_mm: physical point in the CT frame; tumor_mask: a mask already on the CT grid.
SegmentResult segment_thorax(const CtVolume& ct, const SegmentParams& p, const std::optional<Vec3d>& tumor_seed_mm,
                             const LabelVolume* tumor_mask, const InfoFn& info);

}  // namespace lungmps::seg
