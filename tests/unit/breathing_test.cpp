// The population breathing model (segmentation/breathing): each lung's map at one amplitude against
// its closed form, the carried labels' volume, and bad amplitudes and fractions refused.
#include <gtest/gtest.h>

#include <cmath>

#include "particles/config.hpp"
#include "particles/error.hpp"
#include "segmentation/breathing.hpp"

using namespace lungmps;

namespace {

// Two box lungs on a 2 mm grid (LPS): the right lung (label 1) x in [-80, -10], the left (2) in
// [10, 80] mm, both y in [-50, 50] and z in [-100, 100] mm, and a tumor (4) inside the right one.
LabelVolume two_boxes() {
  ImageGrid g;
  g.size = {100, 70, 120};
  g.spacing = {2, 2, 2};
  g.origin = {-99, -69, -119};
  LabelVolume v(g);
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        if (std::fabs(p[1]) > 50 || std::fabs(p[2]) > 100) continue;
        if (std::hypot(p[0] + 45, p[1], p[2] + 40) < 10) v.at(i, j, k) = 4;
        else if (p[0] >= -80 && p[0] <= -10) v.at(i, j, k) = 1;
        else if (p[0] >= 10 && p[0] <= 80) v.at(i, j, k) = 2;
      }
  return v;
}

}  // namespace

// A volume change dV: both lungs' volume ratio r = 1 + dV / V exactly, ln s_a = f_a ln r, each map
// fixed at its anchor (the medial wall, the posterior wall, the apex); the carried labels hold the
// lungs' volume times r within the voxels' staircase (3 %: nearest-neighbour sampling moves each
// moving face of a 72 x 102 x 202 mm box by up to half a 2 mm voxel; r - 1 is 9 %).
TEST(Breathing, AVolumeChangeStretchesEachLungAboutItsAnchors) {
  const auto v = two_boxes();
  const double V = seg::lungs_volume_ml(v), dV = 300;
  const seg::BreathingModel m;
  const auto lungs = seg::breathing_maps(v, {"volume_change_ml", dV}, m, 1, "boxes");
  ASSERT_EQ(lungs.size(), 2u);
  for (const auto& b : lungs) {
    EXPECT_NEAR(b.volume_ratio(), 1 + dV / V, 1e-12);
    EXPECT_NEAR(std::log(b.stretch[2]), m.si_fraction * std::log1p(dV / V), 1e-12);
    EXPECT_NEAR(std::log(b.stretch[1]), m.ap_fraction * std::log1p(dV / V), 1e-12);
    const auto a = b.map.apply(b.anchor_mm);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[std::size_t(c)], b.anchor_mm[std::size_t(c)], 1e-9);
    EXPECT_NEAR(b.anchor_mm[2], 99, 1e-9);                       // the apex: the top voxel centre
    EXPECT_NEAR(b.anchor_mm[1], 49, 1e-9);                       // the posterior wall
    EXPECT_NEAR(b.anchor_mm[0], b.label == 1 ? -11 : 11, 1e-9);  // the medial wall
  }
  const auto carried = seg::carry_labels(v, lungs);
  EXPECT_NEAR(seg::lungs_volume_ml(carried) / (V + dV), 1.0, 0.03);
  std::size_t tumor0 = 0, tumor1 = 0;
  for (auto l : v.data) tumor0 += l == 4;
  for (auto l : carried.data) tumor1 += l == 4;
  EXPECT_GT(tumor1, tumor0);  // the tumor carried by its lung's map (it grows with it here: the targets only)
}

// A diaphragm descent D: each lung's base moves down by D exactly (s_SI = 1 + D / H), the other
// axes by the model's fractions of the volume ratio that implies.
TEST(Breathing, ADiaphragmDescentMovesTheBaseByIt) {
  const auto v = two_boxes();
  const seg::BreathingModel m;
  const auto lungs = seg::breathing_maps(v, {"diaphragm_mm", 15}, m, 1, "boxes");
  for (const auto& b : lungs) {
    const Vec3d base{b.anchor_mm[0], b.anchor_mm[1], b.anchor_mm[2] - b.height_mm};
    EXPECT_NEAR(b.map.apply(base)[2] - base[2], -15, 1e-9);
    EXPECT_NEAR(std::log(b.stretch[0]) / std::log(b.stretch[2]), m.lr_fraction / m.si_fraction, 1e-12);
  }
  // A flipped frame (+z inferior): the apex is the lowest z, and the base moves towards +z.
  const auto flipped = seg::breathing_maps(v, {"diaphragm_mm", 15}, m, -1, "boxes");
  EXPECT_NEAR(flipped[0].anchor_mm[2], -99, 1e-9);
}

TEST(Breathing, BadAmplitudesAndFractionsAreRefused) {
  const auto v = two_boxes();
  const seg::BreathingModel m;
  EXPECT_THROW(seg::breathing_maps(v, {"volume_change_ml", -0.9 * seg::lungs_volume_ml(v)}, m, 1, "boxes"), InputError);
  EXPECT_THROW(seg::breathing_maps(v, {"volume_change_ml", std::nan("")}, m, 1, "boxes"), InputError);
  LabelVolume empty(v.grid);
  EXPECT_THROW(seg::breathing_maps(empty, {"volume_change_ml", 100}, m, 1, "empty"), InputError);
  ConfigReader r(nlohmann::json{{"si_fraction", 0.5}, {"ap_fraction", 0.3}, {"lr_fraction", 0.3}}, "model.json");
  EXPECT_THROW(seg::read_breathing_model(r), UsageError);
}
