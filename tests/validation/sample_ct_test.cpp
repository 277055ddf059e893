// sample_ct/ is the phantom generator's output: regenerate it and check that it still matches.
#include <gtest/gtest.h>

#include <cmath>

#include "segmentation/image_io.hpp"
#include "segmentation/phantom.hpp"
#include "test_env.hpp"

using namespace lungmps;
using namespace lungmps::seg;

TEST(SampleCt, MatchesTheGenerator) {
  const auto dir = test::source_dir() / "sample_ct";
  ThoraxPhantom ph;
  for (auto phase : {Phase::exhale, Phase::inhale}) {
    const std::string n = phase == Phase::exhale ? "exhale" : "inhale";
    const auto ct = read_ct((dir / (n + "_ct.nii.gz")).string());
    const auto lab = read_labels((dir / (n + "_labels.nii.gz")).string());
    const auto gen = ph.make(phase);
    ASSERT_TRUE(ct.grid.same_geometry(gen.ct.grid)) << n;
    ASSERT_TRUE(lab.grid.same_geometry(gen.labels.grid)) << n;
    std::size_t label_diff = 0;
    double hu_diff = 0, hu_max = 0;
    for (std::size_t i = 0; i < lab.data.size(); ++i) {
      label_diff += lab.data[i] != gen.labels.data[i];
      const double d = std::fabs(double(ct.data[i]) - double(gen.ct.data[i]));
      hu_diff += d;
      hu_max = std::max(hu_max, d);
    }
    // Labels are decided at voxel centres; a different libm may flip a voxel exactly on a surface.
    EXPECT_LE(double(label_diff), 1e-4 * double(lab.data.size())) << n;
    EXPECT_LT(hu_diff / double(ct.data.size()), 0.05) << n;
    EXPECT_LE(hu_max, 2.0) << n;
  }
}
