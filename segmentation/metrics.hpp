#pragma once
// Label statistics and overlap metrics in physical units (ml, mm).
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct LabelStats {
  std::size_t voxels = 0;
  double volume_ml = 0;
  Vec3d centroid_mm{0, 0, 0};
  Vec3d bbox_min_mm{0, 0, 0}, bbox_max_mm{0, 0, 0};  // of voxel centres
};
LabelStats label_stats(const LabelVolume& v, std::uint8_t label);
// Every label's statistics in one pass (indexed by label; an absent label's are all 0).
std::vector<LabelStats> all_label_stats(const LabelVolume& v);

// Which way the anatomy says is superior, from the shape of one lung (frame check, not trusted
// axes): over the columns of the label along the image axis nearest the patient's z, the Pearson
// correlations of a column's distance from the footprint's centroid with the z (mm) of its highest
// voxel (top) and of its lowest (bottom). The apex is a dome and the base sits on the diaphragm's
// dome, so both surfaces rise towards the footprint's centre: both correlations are negative when +z
// is superior, both positive when the z axis is flipped. A face cut by the field of view is flat and
// says little (near 0), so each surface is judged on its own. columns: how many were seen.
struct SuperiorCue {
  std::size_t columns = 0;
  double top_r = 0, bottom_r = 0;
  // +1: +z superior, -1: -z superior (both surfaces agree, |r| >= 0.2), 0: no verdict.
  int verdict() const {
    if (columns < 50) return 0;
    if (top_r <= -0.2 && bottom_r <= -0.2) return 1;
    if (top_r >= 0.2 && bottom_r >= 0.2) return -1;
    return 0;
  }
};
SuperiorCue superior_cue(const LabelVolume& v, std::uint8_t label);

// The frame checked, not trusted (lungmps-voxelize): label 1 (right lung) must lie on the patient's
// right (smaller x in LPS) of label 2, else a warning (swapped labels or a flipped x axis); the
// superior axis from the lungs' shapes (superior_cue): `want` "auto" takes -z where both lungs say
// so (with a warning), "+z" / "-z" keep the frame's or flip it (a warning where the shapes
// disagree). `source` names the map in the warnings.
struct FrameCheck {
  double superior_z = 1;
  nlohmann::json record;  // superior_z, superior, the cues per lung
};
FrameCheck check_frame(const LabelVolume& labels, const std::string& want, const std::string& source,
                       const std::function<void(const std::string&)>& warn);

// Dice of (a == la) and (b == lb); both volumes on the same grid.
double dice(const LabelVolume& a, std::uint8_t la, const LabelVolume& b, std::uint8_t lb);

struct SurfaceDistance {
  double mean_mm = 0, p95_mm = 0, max_mm = 0;
};
// Symmetric surface distance between the boundaries of (a == la) and (b == lb) (same grid).
SurfaceDistance surface_distance(const LabelVolume& a, std::uint8_t la, const LabelVolume& b, std::uint8_t lb);

// Nearest-neighbour resampling of a label map onto another grid (physical frame kept).
LabelVolume resample_nearest(const LabelVolume& src, const ImageGrid& target);

// Binary mask of label == l (l == 0: every non-zero label).
LabelVolume select_label(const LabelVolume& v, std::uint8_t l);

}  // namespace lungmps::seg

#include <nlohmann/json.hpp>
namespace lungmps::seg {
// Per-label summary {"right_lung": {"label":1,"volume_ml":..,"centroid_mm":[..],"bbox_mm":[[..],[..]]}, ...}
nlohmann::json label_report(const LabelVolume& v);
const char* label_name(std::uint8_t l);
// The same, with "label_<l>" for the others (a key per label in the stage summaries).
std::string label_key(std::uint8_t l);
}  // namespace lungmps::seg
