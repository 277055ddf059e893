// What lungmps-compare computes (pipeline/compare_ops): label maps and CTs carried by a known field,
// the CT similarity, and the run's own stage summaries.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "particles/error.hpp"
#include "pipeline/compare/compare_ops.hpp"
#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

namespace {

// A 1 mm grid of 40^3 voxels from the origin, and a label-1 box of voxels [10, 20)^3.
LabelVolume box_labels() {
  ImageGrid g;
  g.size = {40, 40, 40};
  LabelVolume v(g);
  for (std::size_t k = 10; k < 20; ++k)
    for (std::size_t j = 10; j < 20; ++j)
      for (std::size_t i = 10; i < 20; ++i) v.at(i, j, k) = 1;
  return v;
}

}  // namespace

// A rigid shift of 3 mm along x carried by particles (2 mm lattice over the box and around it):
// the forward-mapped and the pulled-back labels are the box moved 3 voxels, the pull-back field
// is -3 mm where defined, and the start CT pulled back is the CT moved 3 voxels.
TEST(CompareOps, ARigidShiftMovesLabelsAndCtByItsVoxels) {
  const auto start = box_labels();
  auto ps = lattice_block(16, 16, 16, 2.0);  // 0-32 mm
  std::vector<double> u(3 * ps.size(), 0.0);
  for (std::size_t i = 0; i < ps.size(); ++i) u[3 * i] = 3.0;
  const DisplacementField field(ps, u);
  VectorVolume forward, back;
  LabelVolume defined, back_defined;
  const auto pushed = warp_labels(start, start.grid, field, &forward, &defined);
  pullback_field(forward, defined, pushed, field, &back, &back_defined);
  const auto pulled = pull_labels_back(start, back, back_defined, pushed);
  std::size_t wrong_pushed = 0, wrong_pulled = 0, checked = 0;
  double worst = 0;
  for (std::size_t k = 0; k < 40; ++k)
    for (std::size_t j = 0; j < 40; ++j)
      for (std::size_t i = 0; i < 40; ++i) {
        const std::uint8_t want = (i >= 13 && i < 23 && j >= 10 && j < 20 && k >= 10 && k < 20) ? 1 : 0;
        wrong_pushed += pushed.at(i, j, k) != want;
        wrong_pulled += pulled.at(i, j, k) != want;
        if (back_defined.at(i, j, k)) {
          ++checked;
          const auto& b = back.at(i, j, k);
          worst = std::max({worst, std::fabs(b[0] + 3.0), std::fabs(double(b[1])), std::fabs(double(b[2]))});
        }
      }
  EXPECT_EQ(wrong_pushed, 0u);
  EXPECT_EQ(wrong_pulled, 0u);
  EXPECT_GT(checked, 1000u);
  EXPECT_LT(worst, 1e-4);
  // A CT ramp in x: pulled back by 3 mm it reads the value 3 voxels upstream where defined, and
  // itself elsewhere.
  CtVolume ct(start.grid);
  for (std::size_t k = 0; k < 40; ++k)
    for (std::size_t j = 0; j < 40; ++j)
      for (std::size_t i = 0; i < 40; ++i) ct.at(i, j, k) = std::int16_t(10 * i);
  const auto moved = pull_ct_back(ct, back, back_defined);
  for (std::size_t i = 13; i < 23; ++i) { EXPECT_EQ(moved.at(i, 15, 15), std::int16_t(10 * (i - 3))) << i; }
  EXPECT_EQ(moved.at(2, 2, 2), ct.at(2, 2, 2));  // outside the field: unmoved
}

TEST(CompareOps, CtSimilarityInsideTheLungs) {
  const auto region = box_labels();
  CtVolume a(region.grid), b(region.grid), c(region.grid);
  for (std::size_t q = 0; q < a.data.size(); ++q) {
    a.data[q] = std::int16_t(int(q % 97) - 900);
    b.data[q] = a.data[q];
    c.data[q] = std::int16_t(-a.data[q] - 1500);
  }
  const auto same = ct_similarity(a, b, region), opposite = ct_similarity(a, c, region);
  EXPECT_EQ(same.n, 1000u);
  EXPECT_NEAR(same.ncc, 1.0, 1e-12);
  EXPECT_EQ(same.mean_abs, 0.0);
  EXPECT_NEAR(opposite.ncc, -1.0, 1e-12);
}

// The run's stages through the summaries' inputs and outputs: a decoy beside them and the phantom
// that made the input data are not counted; each stage once.
TEST(CompareOps, StageSummariesFollowTheRunsOwnInputs) {
  const auto d = test::scratch("summaries");
  for (const char* f : {"seg", "vox", "sim", "decoy", "data"}) fs::create_directories(d / f);
  auto put = [&](const fs::path& p, const std::string& stage, double wall, const std::vector<std::string>& inputs,
                 const std::vector<std::string>& outputs) {
    nlohmann::json j = {{"stage", stage}, {"wall_time_s", wall}, {"outputs", outputs}, {"inputs", nlohmann::json::array()}};
    for (const auto& i : inputs) j["inputs"].push_back({{"path", i}, {"role", "x"}});
    test::write_file(p, j.dump());
  };
  put(d / "data/phantom.json", "phantom", 9, {}, {"ct.nii.gz"});
  put(d / "seg/segment.json", "segment", 1, {(d / "data/ct.nii.gz").string()}, {"labels.nii.gz"});
  put(d / "vox/voxelize.json", "voxelize", 2, {(d / "seg/labels.nii.gz").string()}, {"particles.vtu"});
  put(d / "decoy/voxelize.json", "voxelize", 99, {}, {"particles.vtu"});
  put(d / "sim/simulate.json", "simulate", 3, {(d / "vox/particles.vtu").string(), (d / "seg/labels.nii.gz").string()}, {"final.vtu"});
  Logger log;
  const auto got = upstream_stage_summaries(d / "sim/simulate.json", log);
  std::map<std::string, double> w;
  for (const auto& [name, j] : got) w[name] = j["wall_time_s"];
  EXPECT_EQ(w, (std::map<std::string, double>{{"seg", 1}, {"sim", 3}, {"vox", 2}}));
  EXPECT_EQ(got.size(), 3u);
  fs::remove_all(d);
}

// A centroid track is read linearly between its samples and held at its ends; an empty one is an
// input error.
TEST(CompareOps, TrackAtInterpolatesAndHolds) {
  const std::vector<std::array<double, 4>> tr = {{0.0, 0, 0, 0}, {1.0, 1, -2, 4}, {3.0, 3, -2, 0}};
  const auto a = track_at(tr, 0.25);
  EXPECT_NEAR(a[0], 0.25, 1e-12);
  EXPECT_NEAR(a[1], -0.5, 1e-12);
  EXPECT_NEAR(a[2], 1.0, 1e-12);
  const auto b = track_at(tr, 2.0);
  EXPECT_NEAR(b[0], 2.0, 1e-12);
  EXPECT_NEAR(b[2], 2.0, 1e-12);
  EXPECT_NEAR(track_at(tr, -1)[2], 0.0, 1e-12);
  EXPECT_NEAR(track_at(tr, 9)[0], 3.0, 1e-12);
  EXPECT_THROW(track_at({}, 1.0), InputError);
}

// The hysteresis of an elliptic breathing loop: SI (z) from 0 down to -2a and back, AP (y) out by
// +b on the way down and -b on the way back: area pi a b, width 2 b at mid-amplitude (-a).
TEST(CompareOps, HysteresisLoopOfAnEllipseAndOfAPathThatRetracesItself) {
  const double a = 10, b = 1.5, pi = std::acos(-1.0);
  std::vector<Vec3d> ellipse, line;
  for (int i = 0; i < 720; ++i) {
    const double th = 2 * pi * i / 720;
    ellipse.push_back({0.2 * std::sin(th), b * std::sin(th), -a * (1 - std::cos(th))});
    line.push_back({0, 0.1 * (1 - std::cos(th)), -a * (1 - std::cos(th))});  // the same way in and out
  }
  const auto h = hysteresis_loop(ellipse, 2, 1);
  EXPECT_NEAR(h.area_mm2, pi * a * b, 1e-3 * pi * a * b);
  EXPECT_NEAR(h.width_mm, 2 * b, 1e-3);
  EXPECT_NEAR(h.width_at_mm, -a, 0.21 * a);  // the level grid's step is 2 % of the amplitude; the width is flat at its top
  EXPECT_NEAR(h.amplitude_mm, 2 * a, 1e-9);
  EXPECT_NEAR(hysteresis_loop(ellipse, 2, 0).width_mm, 0.4, 1e-3);  // LR: 0.2 mm out, -0.2 back
  const auto l = hysteresis_loop(line, 2, 1);
  EXPECT_NEAR(l.area_mm2, 0, 1e-9);
  EXPECT_NEAR(l.width_mm, 0, 1e-9);
  EXPECT_NEAR(hysteresis_loop({{0, 0, 0}, {0, 1, -1}}, 2, 1).area_mm2, 0, 0) << "two points enclose nothing";
}
