// Global alignment (segmentation/align): a known affine map of a lung-like shape recovered from the
// two masks, and its parts.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "particles/error.hpp"
#include "segmentation/align.hpp"

using namespace lungmps;

namespace {

// A lung-like body (mm, LPS): an ellipsoid of semi-axes 45 x 60 x 100 mm about the origin with its
// lower fifth flattened into a dome (the diaphragm) and one flank bulging, so that no rotation or
// reflection maps it onto itself.
bool lung_shape(double x, double y, double z) {
  const double e = (x / 45) * (x / 45) + (y / 60) * (y / 60) + (z / 100) * (z / 100);
  if (e > 1) return false;
  const double dome = -70 + 25 * (1 - (x * x + y * y) / (45.0 * 45.0));
  if (z < dome) return false;
  return !(x > 20 && y > 10 && z > 40);  // a notch on one flank
}

// The mask of {x : inside(phi^-1(x))} on a grid of 2 mm from `origin` with `n` voxels per axis.
template <typename Inside>
LabelVolume mask(const Vec3d& origin, std::array<std::size_t, 3> n, Inside inside) {
  ImageGrid g;
  g.size = n;
  g.spacing = {2, 2, 2};
  g.origin = origin;
  LabelVolume v(g);
  for (std::size_t k = 0; k < n[2]; ++k)
    for (std::size_t j = 0; j < n[1]; ++j)
      for (std::size_t i = 0; i < n[0]; ++i) v.at(i, j, k) = inside(g.to_physical(double(i), double(j), double(k))) ? 1 : 0;
  return v;
}

}  // namespace

// The end mask is the start mask carried by y = A x + t, A a rotation of 6 degrees about a tilted
// axis times stretches 1.25 (SI), 1.10 and 1.05, t = (8, -12, 35) mm (a breath-hold pair's motion),
// drawn on a grid of its own: the alignment recovers the map to the voxels' accuracy: A within
// 0.02, each point of the body within 1 mm (half a voxel), the rotation within 1 degree, the
// stretches within 0.02 and the volume ratio within 2 %; the stages go translation -> rigid -> affine with
// Dice rising to 0.97 or more, and a label that only one map has is skipped, said so.
TEST(Align, RecoversAKnownAffineMapOfALungShape) {
  const double th = 6 * M_PI / 180;
  const double ax[3] = {0.3 / std::sqrt(0.3 * 0.3 + 0.2 * 0.2 + 1), 0.2 / std::sqrt(0.3 * 0.3 + 0.2 * 0.2 + 1),
                        1 / std::sqrt(0.3 * 0.3 + 0.2 * 0.2 + 1)};
  // Rodrigues' rotation about ax, then A = R diag(1.05, 1.10, 1.25).
  double R[3][3];
  const double c = std::cos(th), s = std::sin(th);
  for (int r = 0; r < 3; ++r)
    for (int q = 0; q < 3; ++q) R[r][q] = (r == q ? c : 0) + (1 - c) * ax[r] * ax[q];
  R[0][1] -= s * ax[2], R[0][2] += s * ax[1], R[1][0] += s * ax[2], R[1][2] -= s * ax[0], R[2][0] -= s * ax[1], R[2][1] += s * ax[0];
  const double S[3] = {1.05, 1.10, 1.25};
  Mat3d A;
  for (int r = 0; r < 3; ++r)
    for (int q = 0; q < 3; ++q) A[std::size_t(3 * r + q)] = R[r][q] * S[q];
  const Vec3d t{8, -12, 35};
  seg::AffineMap truth;
  truth.A = A;
  truth.t = t;
  const auto start = mask({-60, -76, -110}, {61, 77, 111}, [](const Vec3d& p) { return lung_shape(p[0], p[1], p[2]); });
  auto end = mask({-70, -96, -120}, {81, 97, 151}, [&](const Vec3d& p) {
    return lung_shape(truth.apply_inverse(p)[0], truth.apply_inverse(p)[1], truth.apply_inverse(p)[2]);
  });
  end.data[0] = 4;  // a voxel of a tumor label the start map lacks
  std::vector<std::string> said;
  const auto al = seg::align_labels(start, end, {1, 4}, seg::AlignParams{}, [&](const std::string& m) { said.push_back(m); });
  ASSERT_EQ(al.size(), 1u);
  const auto& la = al[0];
  ASSERT_EQ(la.stages.size(), 3u);
  EXPECT_EQ(la.stages[0].name, "translation");
  EXPECT_EQ(la.stages[2].name, "affine");
  const auto& m = la.map();
  double worst_a = 0;
  for (int k = 0; k < 9; ++k) worst_a = std::max(worst_a, std::fabs(m.A[std::size_t(k)] - A[std::size_t(k)]));
  // Points of the body: the map's error there.
  double worst_p = 0;
  for (double z = -60; z <= 90; z += 15)
    for (double y = -40; y <= 40; y += 20)
      for (double x = -30; x <= 30; x += 15) {
        if (!lung_shape(x, y, z)) continue;
        const auto a = m.apply({x, y, z}), b = truth.apply({x, y, z});
        worst_p = std::max(worst_p, std::sqrt(std::pow(a[0] - b[0], 2) + std::pow(a[1] - b[1], 2) + std::pow(a[2] - b[2], 2)));
      }
  for (const auto& line : said) std::printf("%s\n", line.c_str());
  const auto parts = seg::decompose(m);
  std::printf(
      "align: A within %.4f, body points within %.3f mm; rotation %.2f deg, stretches %.3f / %.3f / %.3f, volume x%.4f; Dice %.3f -> %.3f "
      "-> %.3f -> %.3f\n",
      worst_a, worst_p, parts.rotation_deg, parts.stretches[0], parts.stretches[1], parts.stretches[2], parts.volume_ratio, la.dice_before,
      la.stages[0].dice, la.stages[1].dice, la.stages[2].dice);
  EXPECT_LT(worst_a, 0.02);
  EXPECT_LT(worst_p, 1.0);
  EXPECT_NEAR(parts.rotation_deg, 6.0, 1.0);
  EXPECT_NEAR(parts.stretches[0], 1.05, 0.02);
  EXPECT_NEAR(parts.stretches[1], 1.10, 0.02);
  EXPECT_NEAR(parts.stretches[2], 1.25, 0.02);
  EXPECT_NEAR(parts.volume_ratio, 1.05 * 1.10 * 1.25, 0.02 * 1.05 * 1.10 * 1.25);
  EXPECT_LT(la.dice_before, la.stages[0].dice);
  EXPECT_LT(la.stages[1].dice, la.stages[2].dice + 1e-9);
  EXPECT_GT(la.stages[2].dice, 0.97);
  bool skipped = false;
  for (const auto& line : said) skipped = skipped || line.find("label 4 is in the end map only") != std::string::npos;
  EXPECT_TRUE(skipped);
  // No label in common: refused.
  EXPECT_THROW(seg::align_labels(start, end, {2}, seg::AlignParams{}, [](const std::string&) {}), InputError);
}

// A map's parts: A = R U for a rotation of 10 degrees about z and stretches 0.9, 1, 1.3 gives them back.
TEST(Align, DecomposesAMapIntoRotationAndStretch) {
  const double th = 10 * M_PI / 180, c = std::cos(th), s = std::sin(th);
  seg::AffineMap m;
  m.A = {c * 0.9, -s * 1.0, 0, s * 0.9, c * 1.0, 0, 0, 0, 1.3};
  const auto p = seg::decompose(m);
  EXPECT_NEAR(p.rotation_deg, 10, 1e-9);
  EXPECT_NEAR(std::fabs(p.rotation_axis[2]), 1, 1e-9);
  EXPECT_NEAR(p.stretches[0], 0.9, 1e-9);
  EXPECT_NEAR(p.stretches[1], 1.0, 1e-9);
  EXPECT_NEAR(p.stretches[2], 1.3, 1e-9);
  EXPECT_NEAR(p.volume_ratio, 0.9 * 1.3, 1e-9);
  const Vec3d x{3, -4, 5};
  const auto y = m.apply(x), back = m.apply_inverse(y);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(back[std::size_t(a)], x[std::size_t(a)], 1e-9);
}
