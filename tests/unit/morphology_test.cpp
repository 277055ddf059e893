#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "particles/error.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "segmentation/lung_split.hpp"
#include "segmentation/segment_lungs.hpp"

using namespace lungmps;
using namespace lungmps::seg;

namespace {
LabelVolume cube(std::size_t n, double sp) {
  ImageGrid g;
  g.size = {n, n, n};
  g.spacing = {sp, sp, sp};
  return LabelVolume(g);
}
// A 21^3 cube at 0.5 mm whose voxels i < 10 are foreground: a flat face at index 9.5 (4.75 mm).
LabelVolume half_space() {
  auto m = cube(21, 0.5);
  for (std::size_t k = 0; k < 21; ++k)
    for (std::size_t j = 0; j < 21; ++j)
      for (std::size_t i = 0; i < 10; ++i) m.at(i, j, k) = 1;
  return m;
}
std::size_t count(const LabelVolume& v) {
  std::size_t c = 0;
  for (auto x : v.data) c += x != 0;
  return c;
}
}  // namespace

TEST(Morphology, DilateSingleVoxelByOneSpacingGivesSixNeighbours) {
  auto m = cube(9, 2.0);
  m.at(4, 4, 4) = 1;
  EXPECT_EQ(count(dilate(m, 2.0)), 7u);
  EXPECT_EQ(count(dilate(m, 2.0 * std::sqrt(2.0))), 19u);
  EXPECT_EQ(count(dilate(m, 2.0 * std::sqrt(3.0))), 27u);
}

TEST(Morphology, ClosingAndOpeningKeepABox) {
  auto m = cube(20, 1.5);
  for (std::size_t k = 5; k < 15; ++k)
    for (std::size_t j = 5; j < 15; ++j)
      for (std::size_t i = 5; i < 15; ++i) m.at(i, j, k) = 1;
  EXPECT_EQ(count(closing(m, 3.0)), 1000u);
  // Opening with a ball rounds the 12 edges and 8 corners off, but keeps the faces.
  const auto o = opening(m, 1.5);
  EXPECT_EQ(o.at(5, 10, 10), 1);
  EXPECT_EQ(o.at(10, 10, 5), 1);
  EXPECT_EQ(count(erode(m, 1.5)), 512u);
}

TEST(Morphology, FillHoles2dFillsEnclosedOnly) {
  auto m = cube(10, 1.0);
  for (std::size_t j = 2; j < 8; ++j)
    for (std::size_t i = 2; i < 8; ++i) m.at(i, j, 5) = (i == 2 || i == 7 || j == 2 || j == 7);
  const auto f = fill_holes_2d(m, 2);
  EXPECT_EQ(count(f), 36u);
  EXPECT_EQ(count(fill_holes(m)), 20u);  // in 3-D the ring's inside opens to the slices above and below
}

TEST(Morphology, ConnectedComponentsSortedBySize) {
  auto m = cube(10, 1.0);
  m.at(0, 0, 0) = 1;
  for (std::size_t i = 3; i < 8; ++i) m.at(i, 5, 5) = 1;
  const auto c = connected_components(m);
  ASSERT_EQ(c.sizes.size(), 2u);
  EXPECT_EQ(c.sizes[0], 5u);
  EXPECT_EQ(c.sizes[1], 1u);
  EXPECT_EQ(c.labels.at(4, 5, 5), 1u);
  EXPECT_EQ(c.labels.at(0, 0, 0), 2u);
}

TEST(Morphology, SignedDistanceIsInMillimetres) {
  const auto d = signed_distance_mm(half_space());
  // Voxel 15 is 6 voxels (3 mm) from the last foreground voxel (9).
  EXPECT_NEAR(d.at(15, 10, 10), 3.0, 1e-4);
  EXPECT_LT(d.at(5, 10, 10), 0.0);
}

TEST(Morphology, SurfaceSignedDistanceIsZeroOnTheVoxelFaces) {
  // Foreground i < 10 at 0.5 mm: the surface is the face at index 9.5, x = 4.75 mm.
  const auto d = surface_signed_distance_mm(half_space());
  EXPECT_NEAR(d.at(15, 10, 10), 2.75, 1e-4);
  EXPECT_NEAR(d.at(10, 10, 10), 0.25, 1e-4);
  EXPECT_NEAR(d.at(9, 10, 10), -0.25, 1e-4);
  EXPECT_NEAR(d.at(5, 10, 10), -2.25, 1e-4);
}

TEST(Morphology, SurfaceSignedDistanceUsesThePitchAcrossTheFace) {
  // Anisotropic voxels (1 x 1 x 3 mm): a face across z is 1.5 mm from the last voxel centre.
  ImageGrid g;
  g.size = {9, 9, 12};
  g.spacing = {1, 1, 3};
  LabelVolume m(g);
  for (std::size_t k = 0; k < 6; ++k)
    for (std::size_t j = 0; j < 9; ++j)
      for (std::size_t i = 0; i < 9; ++i) m.at(i, j, k) = 1;
  const auto d = surface_signed_distance_mm(m);
  EXPECT_NEAR(d.at(4, 4, 5), -1.5, 1e-4);
  EXPECT_NEAR(d.at(4, 4, 8), 7.5, 1e-4);  // centre at z = 24, face at 16.5
}

TEST(Morphology, SurfaceSignedDistanceOfABallMatchesItsRadius) {
  // Voxels whose centre lies within 10 mm of the centre (1 mm voxels). Their staircase surface
  // crosses the x axis at 10.5 mm, but its nearest point to the centre is the corner (9.5, 0.5, 0)
  // of the face between voxels (10, 0, 0) and (10, 1, 0): 9.51 mm away.
  auto m = cube(41, 1.0);
  for (std::size_t k = 0; k < 41; ++k)
    for (std::size_t j = 0; j < 41; ++j)
      for (std::size_t i = 0; i < 41; ++i) {
        const double x = double(i) - 20, y = double(j) - 20, z = double(k) - 20;
        m.at(i, j, k) = x * x + y * y + z * z <= 100;
      }
  const auto d = surface_signed_distance_mm(m);
  EXPECT_NEAR(d.at(20, 20, 20), -std::hypot(9.5, 0.5), 0.1);
  EXPECT_NEAR(d.at(25, 20, 20), -std::hypot(4.5, 0.5), 0.1);
  EXPECT_NEAR(d.at(35, 20, 20), 4.5, 1e-4);
  EXPECT_NEAR(d.at(31, 31, 20), std::sqrt(2.0) * 11 - 10.5, 0.5);
}

// The frame checked, not trusted: label 1 on the patient's left of label 2 (larger x in LPS) is
// warned about, naming the map; --superior -z flips the superior axis and is recorded; an unknown
// choice is refused. (The superior cue itself on domed lungs: SuperiorCue tests and the voxelize
// stage tests on sample_ct, flipped and not.)
TEST(FrameCheck, LeftRightWarnedAndTheSuperiorChoiceKept) {
  ImageGrid g;
  g.size = {20, 10, 10};
  g.spacing = {2, 2, 2};
  LabelVolume v(g);
  for (std::size_t k = 2; k < 8; ++k)
    for (std::size_t j = 2; j < 8; ++j)
      for (std::size_t i = 1; i < 19; ++i) v.at(i, j, k) = i < 10 ? 2 : 1;  // label 1 at larger x: the patient's left
  std::vector<std::string> said;
  auto warn = [&](const std::string& m) { said.push_back(m); };
  const auto a = seg::check_frame(v, "auto", "map.nii.gz", warn);
  ASSERT_EQ(said.size(), 1u);
  EXPECT_NE(said[0].find("map.nii.gz: label 1 (right lung"), std::string::npos) << said[0];
  EXPECT_EQ(a.superior_z, 1.0);  // boxes give no verdict
  said.clear();
  for (auto& x : v.data) x = x == 1 ? 2 : x == 2 ? 1 : x;  // swapped back: no warning
  const auto b = seg::check_frame(v, "-z", "map.nii.gz", warn);
  EXPECT_TRUE(said.empty());
  EXPECT_EQ(b.superior_z, -1.0);
  EXPECT_EQ(b.record["superior"], "-z");
  EXPECT_THROW(seg::check_frame(v, "up", "map.nii.gz", warn), UsageError);
}

// Both lungs as one label split by their bodies: two boxes of label 1 (the larger x in LPS is the
// patient's left) become 1 (right) and 2 (left), a small piece joins the nearer lung, a tumor
// label is kept; a map with label 2 comes back as it was; one body that no erosion parts (a mask of
// one lung) comes back as it was, said so.
TEST(SplitLungLabel, TwoBodiesBecomeRightAndLeft) {
  ImageGrid g;
  g.size = {30, 8, 8};
  LabelVolume v(g);
  for (std::size_t k = 1; k < 7; ++k)
    for (std::size_t j = 1; j < 7; ++j) {
      for (std::size_t i = 1; i < 12; ++i) v.at(i, j, k) = 1;   // right: smaller x, 11 x 6 x 6
      for (std::size_t i = 18; i < 27; ++i) v.at(i, j, k) = 1;  // left: 9 x 6 x 6
    }
  v.at(14, 3, 3) = 1;  // a lone piece nearer the right body's centroid (x 6) than the left's (22)
  v.at(20, 3, 3) = 4;  // a tumor voxel in the left lung
  const auto s = split_lung_label(v, "m.nii.gz");
  EXPECT_TRUE(s.split);
  EXPECT_EQ(s.labels.at(5, 3, 3), 1);
  EXPECT_EQ(s.labels.at(22, 3, 3), 2);
  EXPECT_EQ(s.labels.at(14, 3, 3), 1);
  EXPECT_EQ(s.labels.at(20, 3, 3), 4);
  EXPECT_NEAR(s.right_ml, (11 * 36 + 1) * 1e-3, 1e-9);
  EXPECT_NEAR(s.left_ml, (9 * 36 - 1) * 1e-3, 1e-9);
  const auto again = split_lung_label(s.labels, "m.nii.gz");
  EXPECT_FALSE(again.split);
  EXPECT_EQ(again.labels.data, s.labels.data);
  LabelVolume one(g);
  for (std::size_t k = 1; k < 7; ++k)
    for (std::size_t j = 1; j < 7; ++j)
      for (std::size_t i = 1; i < 12; ++i) one.at(i, j, k) = 1;
  const auto kept = split_lung_label(one, "one.nii.gz");
  EXPECT_FALSE(kept.split);
  EXPECT_TRUE(kept.one_body);
  EXPECT_EQ(kept.labels.data, one.data);
}

// Two lungs that touch: two boxes of 10 x 16 x 16 voxels (1 mm) joined by a bridge 2 voxels thick
// are one body; the split erodes it until the bridge parts (1 mm), grows the two cores back and
// labels the one at smaller x right (1): each box its own lung voxel for voxel, the bridge shared
// by the two at its middle.
TEST(SplitLungLabel, TouchingLungsPartAtTheirContact) {
  ImageGrid g;
  g.size = {90, 20, 20};
  LabelVolume v(g);
  for (std::size_t k = 2; k < 18; ++k)
    for (std::size_t j = 2; j < 18; ++j) {
      for (std::size_t i = 2; i < 42; ++i) v.at(i, j, k) = 1;   // right: x 2..41
      for (std::size_t i = 48; i < 88; ++i) v.at(i, j, k) = 1;  // left: x 48..87
    }
  for (std::size_t k = 9; k < 11; ++k)
    for (std::size_t j = 2; j < 18; ++j)
      for (std::size_t i = 42; i < 48; ++i) v.at(i, j, k) = 1;  // the junction, 2 voxels thick
  const auto s = split_lung_label(v, "touch.nii.gz");
  ASSERT_TRUE(s.split);
  EXPECT_TRUE(s.joined);
  EXPECT_GT(s.erosion_mm, 0.5);
  EXPECT_LE(s.erosion_mm, 2.0);
  std::size_t wrong = 0;
  for (std::size_t k = 2; k < 18; ++k)
    for (std::size_t j = 2; j < 18; ++j) {
      for (std::size_t i = 2; i < 42; ++i) wrong += s.labels.at(i, j, k) != 1;
      for (std::size_t i = 48; i < 88; ++i) wrong += s.labels.at(i, j, k) != 2;
    }
  EXPECT_EQ(wrong, 0u);
  EXPECT_EQ(s.labels.at(43, 5, 9), 1);
  EXPECT_EQ(s.labels.at(46, 5, 9), 2);
  EXPECT_NEAR(s.right_ml + s.left_ml, double(2 * 40 * 16 * 16 + 6 * 16 * 2) * 1e-3, 1e-9);
}
