// Measures on triangle meshes (pipeline/mesh_metrics): the enclosed volume and point-to-mesh
// distances, against a cube's and two spheres' analytic answers.
#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/compare/mesh_metrics.hpp"
#include "pipeline/compare/surfaces.hpp"

using namespace lungmps;

namespace {

// A cube [0, a]^3, two triangles per face, outward.
Surface cube(double a) {
  Surface s;
  for (int k = 0; k < 8; ++k) {
    s.x.push_back(a * (k & 1));
    s.y.push_back(a * ((k >> 1) & 1));
    s.z.push_back(a * ((k >> 2) & 1));
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads)
    for (int t : {0, 1, 2, 0, 2, 3}) s.triangles.push_back(q[t]);
  return s;
}

// The label-map surface of a ball of radius r (mm) on a 1 mm grid.
Surface ball(double r) {
  ImageGrid g;
  g.size = {64, 64, 64};
  g.origin = {-31.5, -31.5, -31.5};
  LabelVolume v(g);
  for (std::size_t k = 0; k < 64; ++k)
    for (std::size_t j = 0; j < 64; ++j)
      for (std::size_t i = 0; i < 64; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= r * r) v.at(i, j, k) = 1;
      }
  return label_surface(v, 1);
}

}  // namespace

TEST(MeshMetrics, CubeVolumeAndDistances) {
  const auto c = cube(10);
  EXPECT_NEAR(mesh_volume_ml(c), 1.0, 1e-12);
  Surface pts;
  // The centre (5 mm from every face), beyond a face, beyond an edge, beyond a corner, on a vertex.
  pts.x = {5, 15, 15, 13, 0};
  pts.y = {5, 5, 14, 14, 0};
  pts.z = {5, 5, 5, 14, 10};
  const auto d = distance_to_mesh(pts, c);
  ASSERT_EQ(d.size(), 5u);
  EXPECT_NEAR(d[0], 5.0, 1e-12);
  EXPECT_NEAR(d[1], 5.0, 1e-12);
  EXPECT_NEAR(d[2], std::sqrt(25.0 + 16.0), 1e-12);        // to the edge x = y = 10
  EXPECT_NEAR(d[3], std::sqrt(9.0 + 16.0 + 16.0), 1e-12);  // to the corner (10, 10, 10)
  EXPECT_NEAR(d[4], 0.0, 1e-12);
}

TEST(MeshMetrics, ConcentricSpheres) {
  const auto a = ball(20), b = ball(23);
  const double pi = std::acos(-1.0);
  // The smoothed staircase of a voxel ball: within 3 % of 4/3 pi r^3.
  EXPECT_NEAR(mesh_volume_ml(a), 4.0 / 3 * pi * 8000 / 1000, 0.03 * 4.0 / 3 * pi * 8);
  const auto d = distance_to_mesh(a, b);
  double mean = 0, lo = 1e300, hi = 0;
  for (double x : d) {
    mean += x / double(d.size());
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  std::printf("sphere 20 mm to sphere 23 mm: %zu vertices, distance mean %.3f mm (%.3f to %.3f)\n", d.size(), mean, lo, hi);
  EXPECT_NEAR(mean, 3.0, 0.25);
  EXPECT_GT(lo, 2.3);
  EXPECT_LT(hi, 3.7);
}
