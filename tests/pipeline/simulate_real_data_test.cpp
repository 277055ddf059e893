// The surface and registration drives through the whole chain on real and phantom data: sample_ct
// against its truth, Learn2Reg case 12's masks, DIR-Lab case 1's two CTs.
#include <gtest/gtest.h>
#include <vtkImageData.h>
#include <vtkMetaImageReader.h>
#include <vtkNew.h>
#include <vtkPolyData.h>
#include <vtkXMLPolyDataReader.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>

#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/metrics.hpp"
#include "solver_fixtures.hpp"
#include "shared_runs.hpp"
#include "test_env.hpp"
#include "simulate_test_util.hpp"

using namespace lungmps;
namespace fs = std::filesystem;
using nlohmann::json;

using namespace lungmps::simtest;

// The headline figures of compare's landmark analysis, for the test log.
static void print_analysis(const char* what, const nlohmann::json& an) {
  const auto& ns = an["near_surface"];
  std::printf("%s analysis: affine residual %.2f mm; at the surface true %.2f normal / %.2f tangential, error %.2f / %.2f mm\n", what,
              an["affine"]["true_motion_residual_mm"].get<double>(), ns["true_normal_mm"].get<double>(),
              ns["true_tangential_mm"].get<double>(), ns["error_normal_mm"].get<double>(), ns["error_tangential_mm"].get<double>());
}

// Start labels -> voxelize (with `vox_args`) -> simulate surface-driven to `target` -> compare with
// `truth` and `landmarks` (compare's `landmark_args`), in out/vox, out/sim, out/cmp; stderr to
// out/err.txt. False (with the step named in the failure) where a stage fails.
static ::testing::AssertionResult surface_driven_chain(const fs::path& out, const fs::path& start, const std::string& vox_args,
                                                       const fs::path& target, const fs::path& truth, const fs::path& landmarks,
                                                       const std::string& landmark_args, const std::string& scene = "surface_driven.json") {
  auto run = [&](const std::string& c) { return test::run(c + " 2>>" + (out / "err.txt").string()); };
  if (run(bin("lungmps-voxelize") + " --labels " + start.string() + vox_args + " --out " + (out / "vox").string()) != 0)
    return ::testing::AssertionFailure() << "voxelize failed";
  if (run(bin("lungmps-simulate") + " --particles " + (out / "vox/particles.vtu").string() + " --scene " +
          (test::source_dir() / "pipeline/scenes" / scene).string() + " --target-labels " + target.string() + " --start-labels " +
          start.string() + " --out " + (out / "sim").string()) != 0)
    return ::testing::AssertionFailure() << "simulate failed";
  if (run(bin("lungmps-compare") + " --initial " + (out / "vox/particles.vtu").string() + " --sim " + (out / "sim").string() +
          " --start-labels " + start.string() + " --end-labels " + truth.string() + " --landmarks " + landmarks.string() + landmark_args +
          " --out " + (out / "cmp").string()) != 0)
    return ::testing::AssertionFailure() << "compare failed";
  return ::testing::AssertionSuccess();
}

// The whole chain on sample_ct, surface-driven, compared with the phantom's true end-inhale labels
// and corresponding points.
TEST(SimulateStage, SampleCtSurfaceDrivenAgainstTheTruth) {
  const auto out = test::scratch("chain");
  const auto s = test::source_dir() / "sample_ct";
  auto run = [&](const std::string& c) { return test::run(c + " 2>>" + (out / "err.txt").string()); };
  ASSERT_EQ(run(bin("lungmps-segment") + " --ct " + (s / "exhale_ct.nii.gz").string() + " --out " + (out / "se").string()), 0);
  ASSERT_EQ(run(bin("lungmps-segment") + " --ct " + (s / "inhale_ct.nii.gz").string() + " --out " + (out / "si").string()), 0);
  // --drop-thin 1 as in the workflow's surface drive (make demo): without it a sheet of single
  // particles under the diaphragm can fold until a pair is crushed.
  ASSERT_TRUE(surface_driven_chain(out, out / "se/labels.nii.gz", " --drop-thin 1", out / "si/labels.nii.gz", s / "inhale_labels.nii.gz",
                                   s / "landmarks.csv",
                                   " --start-ct " + (s / "exhale_ct.nii.gz").string() + " --end-ct " + (s / "inhale_ct.nii.gz").string()));
  const auto r = read_json(out / "cmp/report.json");
  const double tre = r["landmarks"]["error_mm"]["mean"], base = r["landmarks"]["no_motion_mm"]["mean"];
  std::printf("sample_ct surface-driven: TRE %.2f mm (no motion %.2f), Dice right %.3f left %.3f, tumor centroid error %.2f mm\n", tre,
              base, r["labels"]["right_lung"]["dice_simulated_vs_end"].get<double>(),
              r["labels"]["left_lung"]["dice_simulated_vs_end"].get<double>(), r["tumor"]["centroid_error_norm_mm"].get<double>());
  // The targets: TRE < 2 mm, Dice >= 0.95, tumor centroid < 1.5 mm (measured 1.90 mm,
  // 0.986 / 0.982 and 0.74 mm on the pulled-back labels, with the tumor's boundary pulled to the
  // end CT's tumor).
  EXPECT_LT(tre, 2.0);
  EXPECT_LT(tre, 0.15 * base);
  EXPECT_GE(r["labels"]["right_lung"]["dice_simulated_vs_end"].get<double>(), 0.95);
  EXPECT_GE(r["labels"]["left_lung"]["dice_simulated_vs_end"].get<double>(), 0.95);
  EXPECT_LT(r["tumor"]["centroid_error_norm_mm"].get<double>(), 1.5);
  // The tumor keeps its volume (the end CT's tumor is the start's, moved): its particles' affine
  // volume within 5 % (tumor_trajectory.csv, below). The deformed label map, pulled back by the
  // interpolated field, holds the volume the moved mesh encloses: +5.5 % on this 14 ml tumor, a
  // few particles across, where the field's moving least squares blend in the expanding lung
  // around it (the forward-pushed map of before read +1.3 % by losing voxels to collisions).
  EXPECT_LT(std::fabs(r["tumor"]["volume_change_simulated"].get<double>()), 0.08);
  EXPECT_NEAR(r["labels"]["tumor"]["volume_simulated_ml"].get<double>() / r["labels"]["tumor"]["volume_simulated_mesh_ml"].get<double>(),
              r["labels"]["tumor"]["volume_start_ml"].get<double>() / r["labels"]["tumor"]["volume_start_mesh_ml"].get<double>(), 0.02);
  // The pull holds the surface on its target.
  const auto sj = read_json(out / "sim/simulate.json");
  EXPECT_LT(sj["results"]["target_surface"]["distance_to_go_mm"]["mean"].get<double>(), 0.3);
  // The outputs a user takes to other tools: the deformed start labels on the end grid, as the
  // report judged them, and the forward field on the start grid, which carries each landmark to
  // the position compare predicted for it (trilinear on 2.5-3 mm voxels: within 0.3 mm).
  {
    const auto def = seg::read_labels((out / "cmp/deformed_start_labels.nii.gz").string());
    const auto truth = seg::read_labels((s / "inhale_labels.nii.gz").string());
    EXPECT_NEAR(seg::dice(def, 1, truth, 1), r["labels"]["right_lung"]["dice_simulated_vs_end"].get<double>(), 1e-9);
    EXPECT_EQ(test::slurp(out / "cmp/deformed_start_labels.mha").substr(0, 10), "ObjectType");
    const auto fwd = seg::read_vector((out / "cmp/displacement_forward_mm.mha").string());
    const auto mask = seg::read_labels((out / "cmp/displacement_forward_mask.nii.gz").string());
    std::ifstream csv(out / "cmp/landmark_errors.csv");
    std::string line;
    std::getline(csv, line);
    double worst = 0;
    int checked = 0;
    while (std::getline(csv, line) && checked < 200) {
      std::vector<double> v;
      std::stringstream ss(line.substr(line.find(',') + 1));
      for (std::string f; std::getline(ss, f, ',');) v.push_back(std::stod(f));
      const Vec3d a{v[0], v[1], v[2]};
      std::size_t lin;
      if (!fwd.grid.nearest_voxel(a, &lin) || !mask.data[lin]) continue;
      // Only points whose eight surrounding voxels all have the field (not at the tissue's edge).
      const auto cell = trilinear_cell(fwd.grid, a);
      bool inner = true;
      for (auto q : cell.voxel) inner = inner && mask.data[q];
      if (!inner) continue;
      const auto u = sample_vector(fwd, a);
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(a[std::size_t(c)] + u[std::size_t(c)] - v[6 + std::size_t(c)]));
      ++checked;
    }
    std::printf("forward field against compare's predictions: %d landmarks, largest difference %.3f mm\n", checked, worst);
    EXPECT_GT(checked, 100);
    EXPECT_LT(worst, 0.3);
  }
  // The pull-back field on the end grid, checked with a second tool as a user would:
  // plastimatch warp (scripts/install-deps.sh installs it) of the start labels with it gives
  // lungmps's own deformed labels (Dice >= 0.98 per lung) and lands on the end labels (>= 0.95).
  if (std::system("command -v plastimatch > /dev/null 2>&1") == 0) {
    const auto warped = out / "cmp/plastimatch_warped.nii.gz";
    ASSERT_EQ(
        run("plastimatch warp --input " + (out / "se/labels.nii.gz").string() + " --xf " +
            (out / "cmp/displacement_pullback_mm.mha").string() + " --output-img " + warped.string() + " --interpolation nn > /dev/null"),
        0);
    const auto pw = seg::read_labels(warped.string());
    const auto own = seg::read_labels((out / "cmp/deformed_start_labels.nii.gz").string());
    const auto truth = seg::read_labels((s / "inhale_labels.nii.gz").string());
    for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
      const double d_own = seg::dice(pw, l, own, l), d_end = seg::dice(pw, l, truth, l);
      std::printf(
          "plastimatch warp with the pull-back field, label %d: Dice %.4f against lungmps's deformed labels, %.4f against the end labels\n",
          l, d_own, d_end);
      EXPECT_GE(d_own, 0.98);
      EXPECT_GE(d_end, 0.95);
    }
    // The start CT warped by plastimatch (linear) is lungmps's deformed start CT, to the rounding of
    // the two interpolations, inside the field's mask.
    const auto warped_ct = out / "cmp/plastimatch_warped_ct.nii.gz";
    ASSERT_EQ(run("plastimatch warp --input " + (s / "exhale_ct.nii.gz").string() + " --xf " +
                  (out / "cmp/displacement_pullback_mm.mha").string() + " --output-img " + warped_ct.string() + " > /dev/null"),
              0);
    const auto pct = seg::read_ct(warped_ct.string()), oct = seg::read_ct((out / "cmp/deformed_start_ct.nii.gz").string());
    const auto mask = seg::read_labels((out / "cmp/displacement_pullback_mask.nii.gz").string());
    ASSERT_EQ(pct.data.size(), oct.data.size());
    double diff = 0;
    std::size_t n = 0;
    for (std::size_t q = 0; q < mask.data.size(); ++q)
      if (mask.data[q]) {
        diff += std::fabs(double(pct.data[q]) - double(oct.data[q]));
        ++n;
      }
    std::printf("plastimatch's warp of the start CT against lungmps's deformed start CT: mean |difference| %.2f HU over %zu voxels\n",
                diff / double(n), n);
    EXPECT_GT(n, 100000u);
    EXPECT_LT(diff / double(n), 2.0);
  } else {
    std::printf("plastimatch is not installed (scripts/install-deps.sh installs it): the pull-back field is not checked with it\n");
  }
  // tumor_trajectory.csv, without markers: the tumor's centroid over time starts at rest and ends
  // where simulate.json's motion summary puts it, and its final shift lies within 1.5 mm of the
  // shift of the end CT's tumor centroid (the truth), as compare judged it from the labels.
  {
    std::ifstream tr(out / "sim/tumor_trajectory.csv");
    std::string line;
    std::getline(tr, line);
    EXPECT_EQ(line, "time_s,label,name,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm,volume_ml,volume_change,max_displacement_mm");
    std::vector<std::vector<double>> rows;
    while (std::getline(tr, line)) {
      if (line.find(",tumor,") == std::string::npos) continue;
      std::vector<double> v;
      std::stringstream ss(line);
      for (std::string f; std::getline(ss, f, ',');) v.push_back(f == "tumor" ? 0.0 : std::stod(f));
      rows.push_back(v);
    }
    ASSERT_GT(rows.size(), 100u);  // every 0.01 s over 1.3 s
    EXPECT_EQ(rows.front()[0], 0.0);
    EXPECT_EQ(rows.front()[6] * rows.front()[6] + rows.front()[7] * rows.front()[7] + rows.front()[8] * rows.front()[8], 0.0);
    const auto& last = rows.back();
    EXPECT_NEAR(last[0], 1.3, 1e-6);
    const auto shift = sj["results"]["labels"]["tumor"]["centroid_shift_mm"];
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(last[6 + std::size_t(a)], shift[std::size_t(a)].get<double>(), 1e-4);
    const Vec3d end = r["tumor"]["centroid_shift_end_mm"];  // the end CT's tumor centroid minus the start's
    const double err = std::sqrt(std::pow(last[6] - end[0], 2) + std::pow(last[7] - end[1], 2) + std::pow(last[8] - end[2], 2));
    std::printf("tumor trajectory: %zu samples, final centroid shift %.2f mm from the end CT's (compare: %.2f mm)\n", rows.size(), err,
                r["tumor"]["centroid_error_norm_mm"].get<double>());
    EXPECT_LT(err, 1.5);
    EXPECT_NEAR(err, r["tumor"]["centroid_error_norm_mm"].get<double>(), 1.0);
    EXPECT_LT(std::fabs(last[10]), 0.05);  // the tumor keeps its volume (affine estimate)
    // --trajectories with the tumor as a measured marker ("GTV": at rest at 0, the end CT's shift at
    // 1.3 s), without a marker in the simulation: judged against the tumor's centroid, RMSE over the
    // two samples sqrt(err^2 / 2), the largest error err.
    test::write_file(out / "measured.csv", "time_s,marker,dx_mm,dy_mm,dz_mm\n0,GTV,0,0,0\n1.3,GTV," + std::to_string(end[0]) + "," +
                                               std::to_string(end[1]) + "," + std::to_string(end[2]) + "\n");
    ASSERT_EQ(run(bin("lungmps-compare") + " --initial " + (out / "vox/particles.vtu").string() + " --sim " + (out / "sim").string() +
                  " --trajectories " + (out / "measured.csv").string() + " --out " + (out / "cmp3").string()),
              0);
    const auto r3 = read_json(out / "cmp3/report.json");
    ASSERT_TRUE(r3["markers"].contains("GTV")) << r3["markers"].dump();
    EXPECT_NEAR(r3["markers"]["GTV"]["rmse_mm"].get<double>(), err / std::sqrt(2.0), 1e-4);
    EXPECT_NEAR(r3["markers"]["GTV"]["max_error_mm"].get<double>(), err, 1e-4);
    EXPECT_TRUE(fs::exists(out / "cmp3/marker_trajectories.svg"));
  }
  // --frame-labels: the deformed start labels at every frame; the first is the start (the field is
  // zero), the last the end state's deformed labels, voxel for voxel.
  ASSERT_EQ(run(bin("lungmps-compare") + " --initial " + (out / "vox/particles.vtu").string() + " --sim " + (out / "sim").string() +
                " --start-labels " + (out / "se/labels.nii.gz").string() + " --end-labels " + (s / "inhale_labels.nii.gz").string() +
                " --start-ct " + (s / "exhale_ct.nii.gz").string() + " --frame-labels --frame-ct --frame-step 5 --out " +
                (out / "cmp4").string()),
            0);
  {
    std::vector<fs::path> fl, fc;
    for (const auto& e : fs::directory_iterator(out / "cmp4/frames"))
      (e.path().filename().string().rfind("deformed_ct_", 0) == 0 ? fc : fl).push_back(e.path());
    std::sort(fl.begin(), fl.end());
    std::sort(fc.begin(), fc.end());
    ASSERT_EQ(fl.size(), 4u);  // of t = 0, 0.1, ..., 1.3 s every fifth (0, 0.5, 1.0 s) and the last (1.3 s)
    ASSERT_EQ(fc.size(), 4u);
    EXPECT_EQ(fc[1].filename().string(), "deformed_ct_000005.nii.gz");
    EXPECT_EQ(fc[3].filename().string(), "deformed_ct_000013.nii.gz");
    const auto first = seg::read_labels(fl.front().string()), last = seg::read_labels(fl.back().string());
    const auto start = seg::read_labels((out / "se/labels.nii.gz").string());
    const auto final_labels = seg::read_labels((out / "cmp4/deformed_start_labels.nii.gz").string());
    EXPECT_EQ(last.data, final_labels.data);
    for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2), std::uint8_t(4)}) EXPECT_GT(seg::dice(first, l, start, l), 0.999) << int(l);
    // The CT per frame: the first is the start CT (no motion yet, to a tenth of a HU on average),
    // the last the end state's deformed CT voxel for voxel, and the lungs move in between (the
    // frames differ from the start more and more).
    const auto ct0 = seg::read_ct((s / "exhale_ct.nii.gz").string());
    const auto c_first = seg::read_ct(fc.front().string()), c_last = seg::read_ct(fc.back().string());
    EXPECT_EQ(c_last.data, seg::read_ct((out / "cmp4/deformed_start_ct.nii.gz").string()).data);
    ASSERT_EQ(c_first.data.size(), ct0.data.size());
    auto mean_abs = [&](const CtVolume& a) {
      double d = 0;
      for (std::size_t q = 0; q < a.data.size(); ++q) d += std::fabs(double(a.data[q]) - double(ct0.data[q]));
      return d / double(a.data.size());
    };
    const double d_first = mean_abs(c_first), d_mid = mean_abs(seg::read_ct(fc[1].string())), d_last = mean_abs(c_last);
    std::printf("deformed CT per frame: mean |HU - start| %.3f (t 0), %.2f (t 0.5 s), %.2f (t 1.3 s)\n", d_first, d_mid, d_last);
    EXPECT_LT(d_first, 0.1);
    EXPECT_GT(d_mid, 10 * (d_first + 0.1));
    EXPECT_GT(d_last, d_mid);
  }
  EXPECT_TRUE(fs::exists(out / "cmp/surface_simulated_right_lung.vtp"));
  EXPECT_TRUE(fs::exists(out / "cmp/landmark_errors.svg"));
  EXPECT_TRUE(fs::exists(out / "cmp/landmark_displacement.svg"));
  // What the error is made of: the phantom's motion is nearly affine (its best affine fit leaves
  // 0.85 mm); at the start surface it is mostly sliding (4.4 mm normal, 12.8 mm tangential), and a
  // normal-only pull recovers the sliding by elasticity (tangential error 2.0 mm).
  const auto& an = r["landmarks"]["analysis"];
  print_analysis("sample_ct", an);
  EXPECT_LT(an["affine"]["true_motion_residual_mm"].get<double>(), 1.5);
  EXPECT_LT(an["true_motion_polynomial_residual_mm"]["3"].get<double>(), 0.3);  // the phantom's field is cubic at most (0.03 mm)
  EXPECT_GT(an["near_surface"]["n"].get<int>(), 100);
  EXPECT_GT(an["near_surface"]["true_tangential_mm"].get<double>(), 2 * an["near_surface"]["true_normal_mm"].get<double>());
  EXPECT_LT(an["near_surface"]["error_tangential_mm"].get<double>(), 0.25 * an["near_surface"]["true_tangential_mm"].get<double>());
  EXPECT_LT(an["near_surface"]["error_normal_mm"].get<double>(), 0.6);
  // And per lung (the start labels carry two): nearly every point lies in one of them.
  const auto& bl = r["landmarks"]["analysis_by_label"];
  ASSERT_TRUE(bl.contains("right_lung") && bl.contains("left_lung")) << bl.dump();
  const int nl =
      bl["right_lung"]["n"].get<int>() + bl["left_lung"]["n"].get<int>() + (bl.contains("tumor") ? bl["tumor"]["n"].get<int>() : 0);
  EXPECT_LE(nl, an["n"].get<int>());
  EXPECT_GE(nl, int(0.95 * an["n"].get<int>()));
  for (const char* l : {"right_lung", "left_lung"}) EXPECT_LT(bl[l]["affine"]["true_motion_residual_mm"].get<double>(), 1.5) << l;
  // The deformed start CT (by the pull-back field) against the end CT inside the end lungs: closer
  // than the start CT is (sample_ct: NCC 0.22 -> 0.76, mean |HU difference| 168 -> 40).
  const auto& cs = r["ct_similarity"];
  std::printf("start CT against end CT inside the end lungs: NCC %.3f -> %.3f, mean |HU difference| %.1f -> %.1f\n",
              cs["ncc_before"].get<double>(), cs["ncc_after"].get<double>(), cs["mean_abs_hu_difference_before"].get<double>(),
              cs["mean_abs_hu_difference_after"].get<double>());
  EXPECT_GT(cs["ncc_after"].get<double>(), cs["ncc_before"].get<double>() + 0.3);
  EXPECT_LT(cs["mean_abs_hu_difference_after"].get<double>(), 0.5 * cs["mean_abs_hu_difference_before"].get<double>());
  // The report gathers each stage's wall time and peak memory from this run's summaries: the
  // simulation's and, through their inputs, voxelize's and both segmentations' (a summary of
  // another run beside them is not counted; checked by compare run again with a decoy beside).
  for (const char* st : {"se", "si", "vox", "sim"}) {
    EXPECT_GT(r["stage_wall_time_s"].value(st, 0.0), 0.0) << st;
    EXPECT_GT(r["stage_peak_resident_mb"].value(st, 0.0), 1.0) << st;
  }
  EXPECT_EQ(r["stage_wall_time_s"].size(), 4u) << r["stage_wall_time_s"].dump();
  // The surfaces: the moved start mesh against the end mesh (both ways), p95 under 3 mm (the label
  // maps pushed forward had holes: p95 14.7 / 21.2 mm before); the deformed label map holds the
  // volume the moved mesh encloses; vertices without a particle within the field's support counted.
  for (const char* l : {"right_lung", "left_lung"}) {
    const auto& lj = r["labels"][l];
    std::printf(
        "%s: surface distance mean %.2f p95 %.2f max %.2f mm; label map %.1f ml, moved mesh %.1f ml; %d of %d vertices unsupported\n", l,
        lj["surface_distance_mm"]["mean"].get<double>(), lj["surface_distance_mm"]["p95"].get<double>(),
        lj["surface_distance_mm"]["max"].get<double>(), lj["volume_simulated_ml"].get<double>(),
        lj["volume_simulated_mesh_ml"].get<double>(), lj["unsupported_vertices"]["count"].get<int>(),
        lj["unsupported_vertices"]["of"].get<int>());
    EXPECT_LT(lj["surface_distance_mm"]["p95"].get<double>(), 3.0) << l;
    EXPECT_LT(lj["surface_distance_mm"]["mean"].get<double>(), 1.0) << l;
    EXPECT_NEAR(lj["volume_simulated_ml"].get<double>() / lj["volume_simulated_mesh_ml"].get<double>(),
                lj["volume_start_ml"].get<double>() / lj["volume_start_mesh_ml"].get<double>(), 0.01)
        << l;
    EXPECT_LT(lj["unsupported_vertices"]["count"].get<int>(), lj["unsupported_vertices"]["of"].get<int>() / 50) << l;
    EXPECT_EQ(lj["unsupported_vertices"]["beyond_50_mm"].get<int>(), 0) << l;
  }
  fs::create_directories(out / "decoy");
  test::write_file(out / "decoy/voxelize.json", R"({"stage": "voxelize", "wall_time_s": 99, "outputs": ["particles.vtu"], "inputs": []})");
  ASSERT_EQ(run(bin("lungmps-compare") + " --initial " + (out / "vox/particles.vtu").string() + " --sim " + (out / "sim").string() +
                " --out " + (out / "cmp2").string()),
            0);
  const auto r2 = read_json(out / "cmp2/report.json");
  EXPECT_FALSE(r2["stage_wall_time_s"].contains("decoy")) << r2["stage_wall_time_s"].dump();
  EXPECT_EQ(r2["stage_wall_time_s"].size(), 4u) << r2["stage_wall_time_s"].dump();
  fs::remove_all(out);
}

// Learn2Reg case 12 (real lungs, expiration -> inspiration, 2115 corresponding points), surface-driven
// with the expiration scan's cut apex open, as the README's `make run` does it, at 7 mm (half the
// time of the README's 5 mm run).
TEST(SimulateStage, Learn2RegCase12SurfaceDriven) {
  LUNGMPS_REQUIRE_SHARED("learn2reg-lungct-012/case_012_exp.nii.gz");
  const auto d = test::shared_data() / "learn2reg-lungct-012";
  const auto out = test::scratch("l2r");
  // Every lattice node kept (--drop-thin 0; the workflow's surface drive drops thin tissue: 7.76 mm
  // at 7 mm, 2104 points inside the particles): the path of a user's own voxelize.
  ASSERT_TRUE(surface_driven_chain(out, d / "case_012_exp.nii.gz", " --spacing-mm 7 --open superior --open-depth-mm 30",
                                   d / "case_012_insp.nii.gz", d / "case_012_insp.nii.gz", d / "case_012.csv", " --landmarks-voxels"));
  const auto r = read_json(out / "cmp/report.json");
  const double tre = r["landmarks"]["error_mm"]["mean"], base = r["landmarks"]["no_motion_mm"]["mean"];
  std::printf("learn2reg case 12 surface-driven: TRE %.2f mm (no motion %.2f) over %d points\n", tre, base,
              r["landmarks"]["error_mm"]["n"].get<int>());
  // Measured 7.17 mm (7.31 while the start surface was resampled onto the end map's grid; docs/study.md);
  // asserted near that level so that a regression shows.
  EXPECT_EQ(r["landmarks"]["error_mm"]["n"].get<int>(), 2115);
  EXPECT_NEAR(base, 11.70, 0.05);
  EXPECT_LT(tre, 7.6);
  // Why: no affine map comes within 8 mm of these points (the best fit of the true motion itself
  // leaves 9.28 mm at 5 mm spacing); at the start surface the true motion is mostly sliding (5.6 mm
  // normal, 11.5 mm tangential), which a label map does not carry, and the error is mostly
  // tangential (README, "What the landmark error is made of").
  const auto& an = r["landmarks"]["analysis"];
  print_analysis("learn2reg", an);
  EXPECT_GT(an["affine"]["true_motion_residual_mm"].get<double>(), 8.0);
  // Even a cubic field in the start position (60 parameters) fitted to the true points themselves
  // leaves more than the stated 4 mm (4.79 mm).
  EXPECT_GT(an["true_motion_polynomial_residual_mm"]["3"].get<double>(), 4.0);
  EXPECT_GT(an["near_surface"]["true_tangential_mm"].get<double>(), 1.5 * an["near_surface"]["true_normal_mm"].get<double>());
  EXPECT_GT(an["near_surface"]["error_tangential_mm"].get<double>(), 2 * an["near_surface"]["error_normal_mm"].get<double>());
  EXPECT_FALSE(r["landmarks"].contains("analysis_by_label"));  // one label (a binary mask): no split
  fs::remove_all(out);
}

// DIR-Lab case 1 from its two CTs, as a user runs it (`make run CT= END_CT= LANDMARKS=` with no other
// option): both phases segmented from their histograms, the CTs registered inside the lungs, the
// lung surfaces driven by the registration's displacement, the interior by elasticity, scored
// against the expert landmarks. The target: mean error <= 1.2 mm (no motion 4.16 mm over
// these 150 points; measured 1.158 mm, the registration field alone 1.109 mm, the surface drive 1.428 mm).
TEST(SimulateStage, DirLabCase1FromTwoCtsRegistrationDriven) {
  LUNGMPS_REQUIRE_SHARED("dirlab-4dct-case1/case1_exhale_ct.nii.gz");
  const auto d = test::shared_data() / "dirlab-4dct-case1";
  const auto out = test::scratch("dirlab");
  const std::string cmd =
      "cd " + test::source_dir().string() + " && make --no-print-directory -f pipeline/workflow.mk run BIN=" + test::bin_dir().string() +
      " THREADS=2 CT=" + (d / "case1_exhale_ct.nii.gz").string() + " END_CT=" + (d / "case1_inhale_ct.nii.gz").string() +
      " LANDMARKS=" + (d / "case1_landmarks_mm.csv").string() + " OUT=" + out.string() + " >" + (out / "make.txt").string() + " 2>&1";
  ASSERT_EQ(test::run(cmd), 0) << test::slurp(out / "make.txt");
  const auto r = read_json(out / "compare/report.json");
  const double tre = r["landmarks"]["error_mm"]["mean"], base = r["landmarks"]["no_motion_mm"]["mean"];
  const auto reg = read_json(out / "register/register.json");
  const auto sim = read_json(out / "simulate/simulate.json");
  std::printf(
      "DIR-Lab case 1 registration-driven: TRE %.3f mm (no motion %.3f) over %d points; the field alone %.3f mm; "
      "%d prescribed particles\n",
      tre, base, r["landmarks"]["error_mm"]["n"].get<int>(), reg["results"]["landmarks"]["error_mm_mean"].get<double>(),
      sim["results"]["prescribed_particles"].get<int>());
  EXPECT_EQ(r["landmarks"]["error_mm"]["n"].get<int>(), 150);
  EXPECT_NEAR(base, 4.16, 0.01);
  EXPECT_LE(tre, 1.2);
  EXPECT_GT(sim["results"]["prescribed_particles"].get<int>(), 1000);
  // Every expert point lies in the segmented start lungs, and the report says so.
  EXPECT_EQ(r["landmarks"]["outside_start_tissue"].get<int>(), 0);
  // The run's own stages, the registration included, are timed in the report.
  EXPECT_GT(r["stage_wall_time_s"].value("register", 0.0), 1.0);
  // The registration lowers the CT difference inside the lungs.
  EXPECT_LT(reg["results"]["mean_abs_difference_hu"]["after"].get<double>(),
            0.6 * reg["results"]["mean_abs_difference_hu"]["before"].get<double>());
  // And the simulation's own: the exhale CT deformed by the particles' pull-back field (compare's
  // deformed_start_ct.nii.gz) correlates better with the inhale CT inside the inhale lungs than the
  // exhale CT does.
  const auto& cs = r["ct_similarity"];
  std::printf(
      "DIR-Lab case 1: exhale CT against inhale CT inside the inhale lungs: NCC %.3f -> %.3f deformed, mean |HU difference| %.1f -> %.1f\n",
      cs["ncc_before"].get<double>(), cs["ncc_after"].get<double>(), cs["mean_abs_hu_difference_before"].get<double>(),
      cs["mean_abs_hu_difference_after"].get<double>());
  EXPECT_GT(cs["ncc_after"].get<double>(), cs["ncc_before"].get<double>() + 0.05);
  EXPECT_LT(cs["mean_abs_hu_difference_after"].get<double>(), cs["mean_abs_hu_difference_before"].get<double>());
  // In ParaView the label maps lie where the particles and the surfaces lie: the .mha copies, read
  // by VTK's MetaImage reader (ParaView's, which ignores an image's direction; DIR-Lab's z axis is
  // reversed), bound the particles and the start surfaces within a voxel.
  const auto ps = read_particles_vtu((out / "voxelize/particles.vtu").string());
  double pl[3] = {1e300, 1e300, 1e300}, ph[3] = {-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < ps.size(); ++i) {
    const auto p = ps.position(i);
    for (int a = 0; a < 3; ++a) pl[a] = std::min(pl[a], p[std::size_t(a)]), ph[a] = std::max(ph[a], p[std::size_t(a)]);
  }
  for (const char* img : {"segment/labels.mha", "compare/deformed_start_labels.mha"}) {
    vtkNew<vtkMetaImageReader> rd;
    rd->SetFileName((out / img).string().c_str());
    rd->Update();
    double b[6];
    rd->GetOutput()->GetBounds(b);
    std::printf("DIR-Lab case 1 in ParaView: %s bounds z %.1f..%.1f mm, the particles %.1f..%.1f mm\n", img, b[4], b[5], pl[2], ph[2]);
    for (int a = 0; a < 3; ++a) {
      EXPECT_LT(b[2 * a], pl[a] + 2.5) << img << " axis " << a;
      EXPECT_GT(b[2 * a + 1], ph[a] - 2.5) << img << " axis " << a;
      EXPECT_GT(b[2 * a], pl[a] - 100) << img << " axis " << a;  // near the particles, not a frame away
      EXPECT_LT(b[2 * a + 1], ph[a] + 100) << img << " axis " << a;
    }
  }
  // The right lung's start surface against its own particles (within three spacings: the cut faces and the
  // thin tissue voxelize drops lie between them; a frame apart would be 200 mm).
  double rl[3] = {1e300, 1e300, 1e300}, rh[3] = {-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (ps.label[i] != 1) continue;
    const auto p = ps.position(i);
    for (int a = 0; a < 3; ++a) rl[a] = std::min(rl[a], p[std::size_t(a)]), rh[a] = std::max(rh[a], p[std::size_t(a)]);
  }
  vtkNew<vtkXMLPolyDataReader> sr;
  sr->SetFileName((out / "compare/surface_start_right_lung.vtp").string().c_str());
  sr->Update();
  double sb[6];
  sr->GetOutput()->GetBounds(sb);
  for (int a = 0; a < 3; ++a) {
    EXPECT_LT(std::fabs(sb[2 * a] - rl[a]), 15.0) << "start surface, axis " << a;
    EXPECT_LT(std::fabs(sb[2 * a + 1] - rh[a]), 15.0) << "start surface, axis " << a;
  }
  // The predictive drive on the same segmentations (DRIVE=predict: the exhale CT's labels and the
  // inhale lungs' volume change, one number, nothing else of the inhale CT): the lungs slide inside a
  // cavity moved by the population breathing model, the strain shared by the exhale CT's regional
  // compliance, the tissue's stiffness from it. Measured 1.629 mm (no motion 4.16; the seeds'
  // calibrated drive 3.70; the best affine map of the true motion 1.43).
  ASSERT_EQ(test::run(cmd.substr(0, cmd.find(" >")) + " DRIVE=predict >" + (out / "make_predict.txt").string() + " 2>&1"), 0)
      << test::slurp(out / "make_predict.txt");
  const auto pr = read_json(out / "compare/report.json");
  const auto amp = read_json(out / "predict/predict.json")["results"]["amplitude"];
  const double pe = pr["landmarks"]["error_mm"]["mean"];
  std::printf("DIR-Lab case 1 predictive drive: %.3f mm (no motion %.3f) from the inhale lungs' volume change %.1f ml\n", pe,
              pr["landmarks"]["no_motion_mm"]["mean"].get<double>(), amp["value"].get<double>());
  EXPECT_EQ(amp["source"], "measured from " + (out / "segment_end/labels.nii.gz").string());
  EXPECT_NEAR(amp["value"].get<double>(), 200.9, 0.5);
  EXPECT_LE(pe, 1.7);
  fs::remove_all(out);
}
