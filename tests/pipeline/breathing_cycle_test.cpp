// A breathing cycle end to end: lungmps-phantom --phases 10 (a known field per phase, one
// tumor, AP hysteresis) as one 4-D NIfTI, split by lungmps-phases, every phase segmented from its
// CT, one simulation through phases 1..9 and back to phase 0 (make run CT4D=...), compare at every
// phase: the tumor's centroid against the phantom's truth and the phase's segmented tumor, the
// landmarks of each phase, and the hysteresis loop against the truth's.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/compare/compare_ops.hpp"
#include "test_env.hpp"

namespace fs = std::filesystem;
using namespace lungmps;

namespace {
// The data rows of a CSV with a header (lines starting with '#' skipped), as numbers where they are.
std::vector<std::vector<std::string>> csv_rows(const fs::path& p) {
  std::ifstream f(p);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  bool header = true;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      header = false;
      continue;
    }
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}
}  // namespace

TEST(BreathingCycle, TenPhasePhantomFromIts4dCtTumorWithinOneAndAHalfMmOfTheTruthAtEveryPhase) {
  const auto dir = test::scratch("cycle");
  const std::string bin = test::bin_dir().string();
  // One CT sample per voxel (no partial-volume supersampling): 10 phases in 2 s instead of 12.
  test::write_file(dir / "phantom.json", "{\"supersample\": 1}");
  ASSERT_EQ(test::run(bin + "/lungmps-phantom --phases 10 --four-d nifti --params " + (dir / "phantom.json").string() + " --out " +
                      (dir / "ph").string() + " 2>/dev/null"),
            0);
  const fs::path P = dir / "ph/phases";
  std::string lms;
  char b[64];
  for (int k = 0; k < 10; ++k) {
    std::snprintf(b, sizeof b, "landmarks_%02d.csv", (k + 1) % 10);  // the simulation's order: 1..9, then 0
    lms += (k ? "," : "") + (P / b).string();
  }
  const std::string cmd = "cd " + test::source_dir().string() + " && make --no-print-directory -f pipeline/workflow.mk run BIN=" + bin +
                          " THREADS=2 SPACING=7 CT4D=" + (P / "ct_4d.nii.gz").string() + " PHASE_LANDMARKS=" + lms +
                          " OUT=" + (dir / "run").string();
  ASSERT_EQ(test::run(cmd + " > " + (dir / "make.txt").string() + " 2>&1"), 0) << test::slurp(dir / "make.txt");

  const auto truth = csv_rows(P / "phases.csv");  // phase, lr, ap, si, true tumor centre x y z
  const auto got = csv_rows(dir / "run/compare/phases.csv");
  ASSERT_EQ(truth.size(), 10u);
  ASSERT_EQ(got.size(), 10u) << test::slurp(dir / "run/compare/phases.csv");
  double worst = 0, max_si = 0;
  int max_si_phase = -1;
  for (std::size_t r = 0; r < got.size(); ++r) {
    const auto& g = got[r];
    const int phase = int(r + 1) % 10;  // rows 1..9 are phases 1..9, row 10 phase 0
    ASSERT_GE(g.size(), 13u);
    EXPECT_NEAR(std::stod(g[1]), 0.4 * double(r + 1), 1e-6) << "phase time";
    // The simulated centroid shift from the true start centre against the true centre of the phase.
    double e2 = 0;
    for (int a = 0; a < 3; ++a) {
      const double c0 = std::stod(truth[0][std::size_t(4 + a)]), ck = std::stod(truth[std::size_t(phase)][std::size_t(4 + a)]);
      e2 += std::pow(c0 + std::stod(g[std::size_t(3 + a)]) - ck, 2);
    }
    const double e_truth = std::sqrt(e2), e_seg = std::stod(g[9]), lm = std::stod(g[11]), still = std::stod(g[12]);
    std::printf("phase %d (t %.1f s): tumor %.3f mm from the truth, %.3f from the segmented tumor; landmarks %.3f mm (no motion %.3f)\n",
                phase, std::stod(g[1]), e_truth, e_seg, lm, still);
    EXPECT_LT(e_truth, 1.5) << "phase " << phase;
    EXPECT_LT(e_seg, 1.5) << "phase " << phase;
    EXPECT_LT(lm, 0.25 * still + 0.3) << "phase " << phase;
    worst = std::max(worst, e_truth);
    if (-std::stod(g[5]) > max_si) max_si = -std::stod(g[5]), max_si_phase = phase;
  }
  // The tumor goes down and comes back: deepest at inhale (phase 5), back at the start at the end.
  EXPECT_EQ(max_si_phase, 5);
  EXPECT_GT(max_si, 15.0);
  EXPECT_LT(std::fabs(std::stod(got.back()[5])), 0.3);
  EXPECT_TRUE(fs::exists(dir / "run/compare/tumor_cycle.svg"));
  EXPECT_TRUE(fs::exists(dir / "run/compare/tumor_loop.svg"));
  // Hysteresis (AP against SI): the truth's loop through the 10 phases' true tumor centres, against
  // the simulated track's and the segmented phases' loops in report.json.
  std::vector<Vec3d> true_path;
  for (const auto& t : truth)
    true_path.push_back(
        {std::stod(t[4]) - std::stod(truth[0][4]), std::stod(t[5]) - std::stod(truth[0][5]), std::stod(t[6]) - std::stod(truth[0][6])});
  const auto h_true = hysteresis_loop(true_path, 2, 1);
  std::ifstream rf(dir / "run/compare/report.json");
  const auto rep = nlohmann::json::parse(rf);
  const auto& hs = rep["phases"]["hysteresis"];
  const double sim_area = hs["simulated"]["ap_si"]["area_mm2"], seg_area = hs["phases"]["ap_si"]["area_mm2"];
  const double sim_width = hs["simulated"]["ap_si"]["width_mm"], seg_width = hs["phases"]["ap_si"]["width_mm"];
  std::printf("hysteresis AP-SI: truth %.2f mm^2 (width %.3f mm), simulated %.2f mm^2 (%.3f), segmented phases %.2f mm^2 (%.3f)\n",
              h_true.area_mm2, h_true.width_mm, sim_area, sim_width, seg_area, seg_width);
  EXPECT_GT(h_true.area_mm2, 1.0) << "the phantom's AP hysteresis makes a loop";
  EXPECT_NEAR(sim_area, h_true.area_mm2, 0.35 * h_true.area_mm2);
  EXPECT_NEAR(seg_area, h_true.area_mm2, 0.35 * h_true.area_mm2);
  EXPECT_NEAR(sim_width, h_true.width_mm, 0.35 * std::fabs(h_true.width_mm));
  EXPECT_TRUE(fs::exists(dir / "run/phases_ct/phases.csv"));
  std::printf("breathing cycle: worst tumor centroid error against the truth %.3f mm over 10 phases\n", worst);
  // The same command again runs nothing.
  ASSERT_EQ(test::run(cmd + " > " + (dir / "make2.txt").string() + " 2>&1"), 0);
  EXPECT_EQ(test::slurp(dir / "make2.txt").find("bin/lungmps-"), std::string::npos) << test::slurp(dir / "make2.txt");
  fs::remove_all(dir);
}
