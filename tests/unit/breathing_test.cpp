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

// Shared by compliance (volume_share compliance): the right lung twice as compliant per ml as the
// left takes dV_l = dV w_l V_l / sum_k w_k V_k, so that its relative volume change is twice the
// left's, and the two still add up to dV; lung_mean_compliance reads each lung's mean.
TEST(Breathing, AVolumeChangeSharedByComplianceGivesEachLungItsShare) {
  const auto v = two_boxes();
  Volume<float> w(v.grid, 0.f);
  for (std::size_t q = 0; q < v.data.size(); ++q) w.data[q] = v.data[q] == 1 ? 2.f : v.data[q] == 2 ? 1.f : 0.f;
  const auto mean = seg::lung_mean_compliance(v, w);
  EXPECT_DOUBLE_EQ(mean[1], 2.0);
  EXPECT_DOUBLE_EQ(mean[2], 1.0);
  const double dV = 300;
  const auto lungs = seg::breathing_maps(v, {"volume_change_ml", dV}, seg::BreathingModel{}, 1, "boxes", &mean);
  ASSERT_EQ(lungs.size(), 2u);
  const double V1 = lungs[0].start_ml, V2 = lungs[1].start_ml;
  EXPECT_NEAR(lungs[0].volume_ratio(), 1 + dV * 2 / (2 * V1 + V2), 1e-12);
  EXPECT_NEAR(lungs[1].volume_ratio(), 1 + dV * 1 / (2 * V1 + V2), 1e-12);
  EXPECT_NEAR((lungs[0].volume_ratio() - 1) * V1 + (lungs[1].volume_ratio() - 1) * V2, dV, 1e-9);
  EXPECT_NEAR((lungs[0].volume_ratio() - 1) / (lungs[1].volume_ratio() - 1), 2.0, 1e-12);
}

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

// The kinematics. On a box lung every line of lung runs from wall to wall, so the columns field is
// the affine map's displacement at every voxel of the left lung (float precision); in the right one
// the tumor adds no length (it does not inflate): below it the base descends (s_SI - 1) times its
// 20 mm chord less than the affine map says. On a lung with a step (a
// lower part wider than its upper part) the columns under the step hang from the step's underside,
// u_SI = -(s_SI - 1) L with L their own length of lung above them, where the affine map takes the
// distance from the apex. The carried labels hold the lungs' volume times r either way (the staircase's 3 %).
TEST(Breathing, ColumnsKinematicsOnABoxIsTheAffineMapAndHangFromTheWallAbove) {
  const auto v = two_boxes();
  seg::BreathingModel columns, affine;
  affine.kinematics = "affine";
  const double V = seg::lungs_volume_ml(v), dV = 300;
  const auto lungs = seg::breathing_maps(v, {"volume_change_ml", dV}, columns, 1, "boxes");
  const auto uc = seg::breathing_field(v, lungs, columns, 1), ua = seg::breathing_field(v, lungs, affine, 1);
  double worst = 0, largest = 0;
  for (std::size_t lin = 0; lin < v.data.size(); ++lin) {
    if (v.data[lin] != 2) continue;
    for (int a = 0; a < 3; ++a) {
      worst = std::max(worst, double(std::fabs(uc.data[lin][std::size_t(a)] - ua.data[lin][std::size_t(a)])));
      largest = std::max(largest, double(std::fabs(ua.data[lin][std::size_t(a)])));
    }
  }
  EXPECT_GT(largest, 5.0);  // the base's descent, mm
  EXPECT_LT(worst, 1e-4);
  {
    std::size_t below;
    ASSERT_TRUE(v.grid.nearest_voxel({-45, 1, -99}, &below));
    EXPECT_NEAR(uc.data[below][2] - ua.data[below][2], (lungs[0].stretch[2] - 1) * 20, 1e-3);
  }
  // Beyond the lungs: three voxels out the field goes on (no zeros for trilinear sampling at the surface).
  const auto& g = v.grid;
  std::size_t lin;
  ASSERT_TRUE(g.nearest_voxel({-45, 1, -103}, &lin));  // two voxels below the right lung's base
  EXPECT_EQ(v.data[lin], 0);
  EXPECT_LT(uc.data[lin][2], -5.0f);
  const auto carried = seg::carry_labels_by_field(v, uc);
  EXPECT_NEAR(seg::lungs_volume_ml(carried) / (V + dV), 1.0, 0.03);

  // A stepped right lung: z in [-100, 100] for x in [-40, -10], only z in [-100, 0] for x in [-80, -40).
  LabelVolume s(v.grid);
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        if (std::fabs(p[1]) > 50 || p[2] < -100 || p[2] > 100 || p[0] < -80 || p[0] > -10) continue;
        if (p[0] < -40 && p[2] > 0) continue;
        s.at(i, j, k) = 1;
      }
  const auto sl = seg::breathing_maps(s, {"volume_change_ml", 200}, columns, 1, "step");
  ASSERT_EQ(sl.size(), 1u);
  const auto us = seg::breathing_field(s, sl, columns, 1);
  const double strain = sl[0].stretch[2] - 1;
  for (const double x : {-60.0, -20.0}) {
    const auto idx = g.to_index({x + 1, 1, -99});  // the bottom voxel's centre of that column
    const auto l = g.linear(std::size_t(std::lround(idx[0])), std::size_t(std::lround(idx[1])), std::size_t(std::lround(idx[2])));
    ASSERT_EQ(s.data[l], 1);
    // Its column: voxel centres from z = -1 (under the step) or 99 (the apex) down to -99.
    const double L = x < -40 ? 98 : 198;
    EXPECT_NEAR(us.data[l][2], -strain * L, 1e-3) << "x " << x;
  }
  // The carried stepped lung keeps the volume ratio.
  EXPECT_NEAR(seg::lungs_volume_ml(seg::carry_labels_by_field(s, us)) / (seg::lungs_volume_ml(s) + 200), 1.0, 0.03);
  // An unknown kinematics is refused, naming the key.
  ConfigReader r(nlohmann::json{{"kinematics", "spline"}}, "model.json");
  EXPECT_THROW(seg::read_breathing_model(r), UsageError);
}

// Regional compliance from the start CT (compliance_scale_mm 0: each voxel's own air fraction F):
// w = (g_max - g) / (1 + g), g = F / (1 - F), g_max = 9 (F_TLC 0.9): F 0.8 -> 1, F 0.7 -> 2; a vessel
// (F < 0.5) and air beyond F_TLC -> 0. A box lung whose lower half is the denser (HU -700 below,
// -800 above) stretches twice as much there: the SI displacement at the top of the lower half is
// -(s_SI - 1) L with L = (100 mm of w 1 - the first half voxel + a half voxel of w 2) / mean w 1.5,
// and at the base the same as a uniform lung's (the volume is the lung's, whichever way it is shared).
// A CT with no parenchyma in a lung is refused, naming the file.
TEST(Breathing, RegionalComplianceFromTheCtSharesTheStrainByAirFraction) {
  const auto v = two_boxes();
  LabelVolume one(v.grid);
  for (std::size_t lin = 0; lin < v.data.size(); ++lin) one.data[lin] = v.data[lin] == 2 ? 2 : 0;
  CtVolume ct(v.grid, std::int16_t(-1000));
  const auto& g = v.grid;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (one.at(i, j, k)) ct.at(i, j, k) = std::int16_t(g.to_physical(double(i), double(j), double(k))[2] > 0 ? -800 : -700);
  seg::BreathingModel m;
  m.compliance_scale_mm = 0;
  const auto w = seg::regional_compliance(one, ct, m, "ct.nii");
  std::size_t top, bottom;
  ASSERT_TRUE(g.nearest_voxel({45, 1, 51}, &top));
  ASSERT_TRUE(g.nearest_voxel({45, 1, -51}, &bottom));
  EXPECT_NEAR(w.data[top], 1.0, 1e-5);
  EXPECT_NEAR(w.data[bottom], 2.0, 1e-5);
  const auto lungs = seg::breathing_maps(one, {"volume_change_ml", 150}, m, 1, "box");
  const auto u = seg::breathing_field(one, lungs, m, 1, &w), uniform = seg::breathing_field(one, lungs, m, 1);
  const double strain = lungs[0].stretch[2] - 1;
  std::size_t upper_lower, base;
  ASSERT_TRUE(g.nearest_voxel({45, 1, -1}, &upper_lower));  // the lower half's top voxel
  ASSERT_TRUE(g.nearest_voxel({45, 1, -99}, &base));
  EXPECT_NEAR(u.data[upper_lower][2], -strain * (100 - 1 + 2) / 1.5, 1e-3);
  EXPECT_NEAR(u.data[base][2], uniform.data[base][2], 1e-3);
  EXPECT_NEAR(uniform.data[upper_lower][2], -strain * 100, 1e-3);
  // A vessel and air beyond F_TLC add no length.
  CtVolume vessel = ct;
  vessel.data[top] = -300;
  vessel.data[bottom] = -950;
  const auto wv = seg::regional_compliance(one, vessel, m, "ct.nii");
  EXPECT_EQ(wv.data[top], 0.f);
  EXPECT_NEAR(wv.data[bottom], 0.f, 1e-5);
  // No parenchyma: refused, naming the file.
  CtVolume dense(v.grid, std::int16_t(-200));
  try {
    seg::regional_compliance(one, dense, m, "dense.nii");
    ADD_FAILURE() << "a CT without parenchyma was taken";
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("dense.nii"), std::string::npos) << e.what(); }
}
