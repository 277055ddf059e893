#include <gtest/gtest.h>

#include <cmath>

#include "particles/grid.hpp"
#include "particles/units.hpp"

using namespace lungmps;

TEST(Grid, PhysicalIndexRoundTripWithObliqueDirection) {
  ImageGrid g;
  g.size = {10, 20, 30};
  g.spacing = {0.8, 1.2, 5.0};
  g.origin = {-100, 50, 20};
  const double c = std::cos(0.3), s = std::sin(0.3);
  g.direction = {c, -s, 0, s, c, 0, 0, 0, -1};  // rotated in-plane, z flipped
  const auto p = g.to_physical(3, 4, 5);
  const auto idx = g.to_index(p);
  EXPECT_NEAR(idx[0], 3, 1e-12);
  EXPECT_NEAR(idx[1], 4, 1e-12);
  EXPECT_NEAR(idx[2], 5, 1e-12);
  int sign = 0;
  EXPECT_EQ(g.image_axis_for(2, &sign), 2);
  EXPECT_EQ(sign, -1);
  EXPECT_NEAR(p[2], 20 - 25.0, 1e-12);
}

TEST(Units, MillimetresToSiAndBack) {
  EXPECT_DOUBLE_EQ(units::mm_to_si(5.0), 0.005);
  EXPECT_DOUBLE_EQ(units::si_to_mm(units::mm_to_si(12.5)), 12.5);
  EXPECT_DOUBLE_EQ(units::mm3_to_si(125.0), 1.25e-7);
}
