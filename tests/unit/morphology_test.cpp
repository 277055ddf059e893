#include <gtest/gtest.h>

#include "segmentation/itk_ops.hpp"
#include "segmentation/morphology.hpp"

using namespace lungmps;
using namespace lungmps::seg;

namespace {
LabelVolume cube(std::size_t n, double sp) {
  ImageGrid g;
  g.size = {n, n, n};
  g.spacing = {sp, sp, sp};
  return LabelVolume(g);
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
  auto m = cube(21, 0.5);
  for (std::size_t k = 0; k < 21; ++k)
    for (std::size_t j = 0; j < 21; ++j)
      for (std::size_t i = 0; i < 10; ++i) m.at(i, j, k) = 1;
  const auto d = signed_distance_mm(m);
  // Voxel 15 is 6 voxels (3 mm) from the last foreground voxel (9).
  EXPECT_NEAR(d.at(15, 10, 10), 3.0, 1e-4);
  EXPECT_LT(d.at(5, 10, 10), 0.0);
}
