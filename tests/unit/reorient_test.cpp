// The label maps written for ParaView (.mha) lie where the particles and surfaces lie, whatever the
// image's direction: the same voxels on a grid of identity direction, checked with VTK's own MetaImage
// reader (the one ParaView uses, which ignores the direction).
#include <gtest/gtest.h>
#include <vtkImageData.h>
#include <vtkMetaImageReader.h>
#include <vtkNew.h>

#include <cmath>

#include "segmentation/image_io.hpp"
#include "segmentation/reorient.hpp"
#include "test_env.hpp"

using namespace lungmps;

namespace {

LabelVolume numbered(const ImageGrid& g) {
  LabelVolume v(g);
  for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = std::uint8_t(i % 251);
  return v;
}

// The physical box of the voxel centres.
void box_of(const ImageGrid& g, double lo[3], double hi[3]) {
  for (int a = 0; a < 3; ++a) lo[a] = 1e300, hi[a] = -1e300;
  for (int c = 0; c < 8; ++c) {
    const auto p =
        g.to_physical(c & 1 ? double(g.size[0] - 1) : 0.0, c & 2 ? double(g.size[1] - 1) : 0.0, c & 4 ? double(g.size[2] - 1) : 0.0);
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[std::size_t(a)]), hi[a] = std::max(hi[a], p[std::size_t(a)]);
  }
}

}  // namespace

// A signed-permutation direction (z reversed as DIR-Lab's, and x and y swapped with y reversed):
// every voxel keeps its physical centre and its label, and VTK's reader reads the .mha's bounds as
// the map's physical box; the map written as it is would lie elsewhere (z: 30..45 against 15..30).
TEST(Reorient, ASignedPermutationDirectionIsFlippedVoxelForVoxel) {
  for (const Mat3d& dir : {Mat3d{1, 0, 0, 0, 1, 0, 0, 0, -1}, Mat3d{0, -1, 0, 1, 0, 0, 0, 0, -1}}) {
    ImageGrid g;
    g.size = {4, 5, 6};
    g.spacing = {1, 2, 3};
    g.origin = {10, 20, 30};
    g.direction = dir;
    const auto v = numbered(g);
    const auto o = seg::identity_direction(v);
    EXPECT_EQ(o.grid.direction, (Mat3d{1, 0, 0, 0, 1, 0, 0, 0, 1}));
    ASSERT_EQ(o.data.size(), v.data.size());
    std::size_t wrong = 0;
    for (std::size_t k = 0; k < g.size[2]; ++k)
      for (std::size_t j = 0; j < g.size[1]; ++j)
        for (std::size_t i = 0; i < g.size[0]; ++i) {
          std::size_t lin;
          ASSERT_TRUE(o.grid.nearest_voxel(g.to_physical(double(i), double(j), double(k)), &lin));
          wrong += o.data[lin] != v.at(i, j, k);
        }
    EXPECT_EQ(wrong, 0u);
    const auto dir_path = test::scratch("reorient");
    const std::string f = (dir_path / "labels.mha").string();
    seg::write_labels(f, o);
    vtkNew<vtkMetaImageReader> r;
    r->SetFileName(f.c_str());
    r->Update();
    double b[6], lo[3], hi[3];
    r->GetOutput()->GetBounds(b);
    box_of(g, lo, hi);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(b[2 * a], lo[a], 1e-4) << "axis " << a;
      EXPECT_NEAR(b[2 * a + 1], hi[a], 1e-4) << "axis " << a;
    }
    std::filesystem::remove_all(dir_path);
  }
}

// An oblique direction (10 degrees about z) is resampled by the nearest voxel onto an identity grid
// of the finest spacing over its box: the box holds every voxel centre of the map, and each label keeps
// its volume within a tenth (the resampling's staircase).
TEST(Reorient, AnObliqueDirectionIsResampledOntoItsBox) {
  const double c = std::cos(10 * M_PI / 180), s = std::sin(10 * M_PI / 180);
  ImageGrid g;
  g.size = {20, 20, 4};
  g.spacing = {2, 2, 2};
  g.origin = {0, 0, 0};
  g.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  LabelVolume v(g);
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) v.at(i, j, k) = std::uint8_t(i < 10 ? 1 : 2);
  const auto o = seg::identity_direction(v);
  EXPECT_EQ(o.grid.direction, (Mat3d{1, 0, 0, 0, 1, 0, 0, 0, 1}));
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        std::size_t lin;
        EXPECT_TRUE(o.grid.nearest_voxel(g.to_physical(double(i), double(j), double(k)), &lin));
      }
  std::size_t n1 = 0, n2 = 0;
  for (auto x : o.data) n1 += x == 1, n2 += x == 2;
  EXPECT_NEAR(double(n1), 800.0, 80.0);
  EXPECT_NEAR(double(n2), 800.0, 80.0);
}
