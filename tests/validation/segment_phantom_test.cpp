// Segmentation of the phantom against its true labels, both phases (asserted: Dice >= 0.97 per lung,
// >= 0.85 tumor).
#include <gtest/gtest.h>

#include <cstdio>

#include "segmentation/metrics.hpp"
#include "segmentation/phantom.hpp"
#include "segmentation/segment_lungs.hpp"

using namespace lungmps;
using namespace lungmps::seg;

namespace {

struct Scores {
  double right, left, tumor, airway;
};

Scores segment_and_score(Phase phase, bool with_seed) {
  ThoraxPhantom ph;
  const auto c = ph.make(phase);
  std::optional<Vec3d> seed;
  if (with_seed) {
    auto t = ph.tumor_centre_mm();
    if (phase == Phase::inhale) {
      const auto u = ph.displacement(t);
      t = {t[0] + u[0], t[1] + u[1], t[2] + u[2]};
    }
    seed = t;
  }
  const auto r = segment_thorax(c.ct, SegmentParams{}, seed, nullptr, [](const std::string&) {});
  Scores s{dice(r.labels, 1, c.labels, 1), dice(r.labels, 2, c.labels, 2), dice(r.labels, 4, c.labels, 4), dice(r.labels, 3, c.labels, 3)};
  std::printf("phase %s seed %d: Dice right %.4f left %.4f tumor %.4f airway %.4f\n", phase == Phase::exhale ? "exhale" : "inhale",
              int(with_seed), s.right, s.left, s.tumor, s.airway);
  return s;
}

}  // namespace

TEST(SegmentPhantom, ExhaleWithoutSeedFindsLungsAndTumor) {
  const auto s = segment_and_score(Phase::exhale, false);
  EXPECT_GE(s.right, 0.97);
  EXPECT_GE(s.left, 0.97);
  EXPECT_GE(s.tumor, 0.85);
  EXPECT_GE(s.airway, 0.5);
}

TEST(SegmentPhantom, InhaleWithoutSeedFindsLungsAndTumor) {
  const auto s = segment_and_score(Phase::inhale, false);
  EXPECT_GE(s.right, 0.97);
  EXPECT_GE(s.left, 0.97);
  EXPECT_GE(s.tumor, 0.85);
}

TEST(SegmentPhantom, TumorFromSeedBothPhases) {
  for (auto ph : {Phase::exhale, Phase::inhale}) {
    const auto s = segment_and_score(ph, true);
    EXPECT_GE(s.tumor, 0.85);
    EXPECT_GE(s.right, 0.97);
    EXPECT_GE(s.left, 0.97);
  }
}
