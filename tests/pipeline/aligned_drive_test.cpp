// The aligned drive (the default with two label maps): lungmps-align's global maps, the target
// carried along them, the lungs grown along their stretch; large breath-hold motion, a moved and
// rotated copy of an end mask, Learn2Reg's README command, and a run that drifts against its targets.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <nlohmann/json.hpp>

#include "pipeline/stage/csv.hpp"
#include "segmentation/image_io.hpp"
#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json read_json(const fs::path& p) {
  std::ifstream f(p);
  return json::parse(f);
}

// make run with the given variables (the README's command), its output in OUT/make.txt.
int make_run(const fs::path& out, const std::string& vars) {
  return test::run("cd " + test::source_dir().string() + " && make --no-print-directory -f pipeline/workflow.mk run BIN=" +
                   test::bin_dir().string() + " THREADS=2 " + vars + " OUT=" + out.string() + " >" + (out / "make.txt").string() + " 2>&1");
}

double landmark_error(const fs::path& out) { return read_json(out / "compare/report.json")["landmarks"]["error_mm"]["mean"]; }

// A large breath-hold pair from the phantom (lungmps-phantom): a patient of 0.85 the default's size,
// the diaphragm 70 mm down, the anterior wall 20 mm forward, the flanks 14 mm out (the lungs +66 /
// +68 % in volume), and the whole patient moved (10, -20, 33) mm on the table (39.8 mm); true points
// every 15 mm (36.0 mm mean motion).
fs::path big_phantom(const fs::path& dir) {
  const auto params = dir / "phantom.json";
  test::write_file(params,
                   R"({"spacing_mm": [3, 3, 3], "anatomy_scale": 0.85, "tumor_centre_mm": [72, 30, -42], "tumor_radius_mm": 12,
                       "diaphragm_descent_mm": 70, "ap_expansion_mm": 20, "lr_expansion_mm": 14, "table_shift_mm": [10, -20, 33],
                       "fov_z_mm": [-250, 215], "landmark_step_mm": 15})");
  const auto ph = dir / "phantom";
  EXPECT_EQ(test::run((test::bin_dir() / "lungmps-phantom").string() + " --params " + params.string() + " --out " + ph.string() +
                      " --log-level error"),
            0);
  return ph;
}

// The phantom pair in the form breath-hold lung masks of COPD studies come in: both lungs one
// label, touching at the midline, and the slices stored feet last (the data's +z towards the feet
// under an unchanged header). Each lung is moved `shift` voxels towards the other along LR, in both
// scans alike (the phantom's mediastinum is wider than such lungs' contact), the tumor belongs to its
// lung and the airways are dropped; each true point moves with its lung (the side of the midline it
// starts on) and is mirrored as the slices are.
void as_one_touching_label_feet_last(const fs::path& ph, const fs::path& dir, long shift) {
  std::array<LabelVolume, 2> v{seg::read_labels((ph / "exhale_labels.nii.gz").string()),
                               seg::read_labels((ph / "inhale_labels.nii.gz").string())};
  const auto& g = v[0].grid;
  int sx = 1, sz = 1;
  const int ax = g.image_axis_for(0, &sx), az = g.image_axis_for(2, &sz);
  const double dx = double(shift) * g.spacing[std::size_t(ax)];
  double midline = 0;  // between the two lungs' centroids (LPS x), in the exhale scan
  {
    double c[3] = {0, 0, 0}, n[3] = {0, 0, 0};
    for (std::size_t q = 0; q < g.voxel_count(); ++q)
      if (const auto l = v[0].data[q]; l == 1 || l == 2) {
        const auto i = q % g.size[0], j = (q / g.size[0]) % g.size[1], k = q / (g.size[0] * g.size[1]);
        c[l] += g.to_physical(double(i), double(j), double(k))[0], n[l] += 1;
      }
    midline = 0.5 * (c[1] / n[1] + c[2] / n[2]);
  }
  const char* name[2] = {"exhale_mask.nii.gz", "inhale_mask.nii.gz"};
  for (int s = 0; s < 2; ++s) {
    LabelVolume out(v[std::size_t(s)].grid);
    const auto& gs = out.grid;
    const long n[3] = {long(gs.size[0]), long(gs.size[1]), long(gs.size[2])};
    for (long k = 0; k < n[2]; ++k)
      for (long j = 0; j < n[1]; ++j)
        for (long i = 0; i < n[0]; ++i) {
          const auto l = v[std::size_t(s)].at(std::size_t(i), std::size_t(j), std::size_t(k));
          if (l != 1 && l != 2 && l != 4) continue;
          const bool right = gs.to_physical(double(i), double(j), double(k))[0] < midline;
          long idx[3] = {i, j, k};
          idx[ax] += (right ? 1 : -1) * sx * shift;  // towards the midline
          idx[az] = n[az] - 1 - idx[az];
          if (gs.inside(idx[0], idx[1], idx[2])) out.data[gs.linear(std::size_t(idx[0]), std::size_t(idx[1]), std::size_t(idx[2]))] = 1;
        }
    seg::write_labels((dir / name[s]).string(), out);
  }
  auto mirror = [&](const LabelVolume& vol, Vec3d p) {
    auto c = vol.grid.to_index(p);
    c[std::size_t(az)] = double(vol.grid.size[std::size_t(az)]) - 1 - c[std::size_t(az)];
    return vol.grid.to_physical(c[0], c[1], c[2]);
  };
  std::string lm = "name,x0,y0,z0,x1,y1,z1\n";
  for (const auto& p : read_point_pairs_csv((ph / "landmarks.csv").string())) {
    const double d = p.a[0] < midline ? dx : -dx;
    auto a = p.a, b = p.b;
    a[0] += d, b[0] += d;
    a = mirror(v[0], a), b = mirror(v[1], b);
    char row[256];
    std::snprintf(row, sizeof row, "%s,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", p.name.c_str(), a[0], a[1], a[2], b[0], b[1], b[2]);
    lm += row;
  }
  test::write_file(dir / "landmarks.csv", lm);
}

}  // namespace

// Large motion with known truth, in the form of the breath-hold masks (above: one label, the lungs
// touching, the data's +z towards the feet): the default command at 5 and 3.5 mm splits the start
// lungs at their contact, takes -z as superior, runs to its end with every pair well within its
// limits, finds the lungs' volume ratios by the alignment (1.65 / 1.69), and the landmark error is
// within 11 % of the truth's motion (measured 3.66 mm at 5 mm, 3.84 at 3.5, of 36.0: an elastic
// column's SI profile against the phantom's smoothstep one; the phantom's own two labels, apart and
// head first, give 3.64 and 3.84). The surface drive without the alignment drifts on it (at 7 mm: the
// right lung's centroid ends 19 mm from its target's, which moved 30 mm): compare fails (exit 3),
// names the lung and keeps nothing; with ALLOW_DRIFT=1 the result is kept with the finding in the
// report.
TEST(AlignedDrive, LargeBreathHoldMotionRunsToItsEndAndTheSurfaceDriveDrifts) {
  const auto out = test::scratch("aligned-big");
  const auto ph = big_phantom(out);
  as_one_touching_label_feet_last(ph, out, 7);  // the lungs 42 mm apart at the closest: 7 voxels of 3 mm each way
  const std::string vars = "LABELS=" + (out / "exhale_mask.nii.gz").string() + " END_LABELS=" + (out / "inhale_mask.nii.gz").string() +
                           " LANDMARKS=" + (out / "landmarks.csv").string();
  const auto run = out / "aligned";
  fs::create_directories(run);
  double e5 = 0;
  for (const std::string sp : {"5", "3.5"}) {  // the second re-runs voxelize and what follows only
    ASSERT_EQ(make_run(run, vars + " SPACING=" + sp), 0) << test::slurp(run / "make.txt");
    const auto r = read_json(run / "compare/report.json");
    const double e = r["landmarks"]["error_mm"]["mean"], none = r["landmarks"]["no_motion_mm"]["mean"];
    const auto sim = read_json(run / "simulate/simulate.json")["results"];
    const auto al = read_json(run / "align/align.json")["results"]["labels"];
    std::printf(
        "large motion at %s mm: landmark error %.2f mm (no motion %.2f mm, %.1f %%); pair ratios %.3f..%.3f; volume x%.3f / x%.3f\n",
        sp.c_str(), e, none, 100 * e / none, sim["pair_ratio_range"]["min"].get<double>(), sim["pair_ratio_range"]["max"].get<double>(),
        al["right_lung"]["parts"]["volume_ratio"].get<double>(), al["left_lung"]["parts"]["volume_ratio"].get<double>());
    EXPECT_GT(none, 35);
    EXPECT_LT(e, 0.11 * none);
    EXPECT_NEAR(al["right_lung"]["parts"]["volume_ratio"].get<double>(), 1.65, 0.05);
    EXPECT_NEAR(al["left_lung"]["parts"]["volume_ratio"].get<double>(), 1.69, 0.05);
    EXPECT_GT(sim["pair_ratio_range"]["min"].get<double>(), 0.3);  // the watch's limits: 0.2 and 3
    EXPECT_LT(sim["pair_ratio_range"]["max"].get<double>(), 2.0);
    EXPECT_TRUE(read_json(run / "split/segment.json")["results"]["lungs_touched"].get<bool>());
    EXPECT_EQ(read_json(run / "voxelize/voxelize.json")["results"]["frame_check"]["superior_z"].get<double>(), -1.0);
    if (sp == "5") e5 = e;
  }
  const auto drift = out / "surface";
  fs::create_directories(drift);
  EXPECT_NE(make_run(drift, vars + " DRIVE=surface SPACING=7"), 0) << test::slurp(drift / "make.txt");
  const std::string said = test::slurp(drift / "make.txt");
  EXPECT_NE(said.find("Error 3"), std::string::npos) << said;  // compare's exit code: a numerical failure
  EXPECT_NE(said.find("the run drifted against its targets: right_lung: the simulated centroid lies"), std::string::npos) << said;
  EXPECT_FALSE(fs::exists(drift / "compare/report.json"));
  EXPECT_FALSE(fs::exists(drift / "compare/compare.json"));
  EXPECT_FALSE(fs::exists(drift / "compare/landmark_errors.csv"));
  ASSERT_EQ(make_run(drift, vars + " DRIVE=surface SPACING=7 ALLOW_DRIFT=1"), 0) << test::slurp(drift / "make.txt");
  const auto kept = read_json(drift / "compare/report.json");
  ASSERT_TRUE(kept.contains("drift"));
  std::printf("surface drive on the large motion: %s; landmark error %.2f mm\n", kept["drift"][0].get<std::string>().c_str(),
              landmark_error(drift));
  EXPECT_GT(landmark_error(drift), 5 * e5);
  fs::remove_all(out);
}

// The elastix breath-hold pair (51 points, 35.3 mm mean motion, the follow-up box 40 mm higher:
// the patient moved), the README's command at 7 mm: 4.04 mm (4.09 at 5 mm; the SI error's mean is
// 2.5 mm: the masks move 2.5-3 mm further up than the points inside them). The same pair with the
// follow-up mask and its points moved a further 30 mm up and rotated by 5 degrees about the
// patient's SI axis (a frame of its own: the voxels as they are, the grid's origin and direction
// moved) gives the same error within 0.2 mm (4.08), and the alignment finds the extra rotation.
TEST(AlignedDrive, ElastixPairAndTheSameMovedAndRotated) {
  LUNGMPS_REQUIRE_SHARED("elastix-3dct-lung/3DCT_lung_followup_mask.mha");
  const auto d = test::shared_data() / "elastix-3dct-lung";
  const auto out = test::scratch("aligned-elastix");
  // The moved copy: y' = R (y - c) + c + (0, 0, 30), R 5 degrees about z, c the grid's centre.
  auto fu = seg::read_labels((d / "3DCT_lung_followup_mask.mha").string());
  const auto& g = fu.grid;
  const Vec3d c = g.to_physical(0.5 * double(g.size[0] - 1), 0.5 * double(g.size[1] - 1), 0.5 * double(g.size[2] - 1));
  const double th = 5 * M_PI / 180, R[9] = {std::cos(th), -std::sin(th), 0, std::sin(th), std::cos(th), 0, 0, 0, 1};
  auto move = [&](const Vec3d& y) {
    Vec3d o;
    for (int r = 0; r < 3; ++r) {
      o[std::size_t(r)] = c[std::size_t(r)] + (r == 2 ? 30.0 : 0.0);
      for (int q = 0; q < 3; ++q) o[std::size_t(r)] += R[3 * r + q] * (y[std::size_t(q)] - c[std::size_t(q)]);
    }
    return o;
  };
  ImageGrid moved = g;
  moved.origin = move(g.origin);
  for (int r = 0; r < 3; ++r)
    for (int q = 0; q < 3; ++q) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += R[3 * r + k] * g.direction[std::size_t(3 * k + q)];
      moved.direction[std::size_t(3 * r + q)] = s;
    }
  fu.grid = moved;
  seg::write_labels((out / "followup_moved.nii.gz").string(), fu);
  std::string lm = "name,x0,y0,z0,x1,y1,z1\n";
  for (const auto& p : read_point_pairs_csv((d / "3DCT_lung_landmarks_mm.csv").string())) {
    const auto b = move(p.b);
    char row[256];
    std::snprintf(row, sizeof row, "%s,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", p.name.c_str(), p.a[0], p.a[1], p.a[2], b[0], b[1], b[2]);
    lm += row;
  }
  test::write_file(out / "landmarks_moved.csv", lm);
  const std::string start = "SPACING=7 LABELS=" + (d / "3DCT_lung_baseline_mask.mha").string();
  const auto a = out / "as_given", b = out / "moved";
  fs::create_directories(a);
  fs::create_directories(b);
  ASSERT_EQ(make_run(a, start + " END_LABELS=" + (d / "3DCT_lung_followup_mask.mha").string() +
                            " LANDMARKS=" + (d / "3DCT_lung_landmarks_mm.csv").string()),
            0)
      << test::slurp(a / "make.txt");
  ASSERT_EQ(make_run(b, start + " END_LABELS=" + (out / "followup_moved.nii.gz").string() +
                            " LANDMARKS=" + (out / "landmarks_moved.csv").string()),
            0)
      << test::slurp(b / "make.txt");
  const double ea = landmark_error(a), eb = landmark_error(b);
  const auto pa = read_json(a / "align/align.json")["results"]["labels"]["right_lung"]["parts"];
  const auto pb = read_json(b / "align/align.json")["results"]["labels"]["right_lung"]["parts"];
  std::printf(
      "elastix pair: %.3f mm; moved 30 mm and rotated 5 degrees: %.3f mm; alignment translation z %.2f -> %.2f mm, rotation %.2f -> %.2f "
      "deg\n",
      ea, eb, pa["translation_mm"][2].get<double>(), pb["translation_mm"][2].get<double>(), pa["rotation_deg"].get<double>(),
      pb["rotation_deg"].get<double>());
  EXPECT_LT(ea, 4.3);
  EXPECT_NEAR(eb, ea, 0.2);
  EXPECT_NEAR(pb["volume_ratio"].get<double>(), pa["volume_ratio"].get<double>(), 0.01);
  EXPECT_GT(pb["rotation_deg"].get<double>(), 2);
  fs::remove_all(out);
}

// Learn2Reg case 12 by the README's command (masks only, both lungs one label, the expiration scan
// without the apex): the lungs split, each aligned, 6.08 mm over the 2,110 points inside the
// particles (no motion 11.70; the surface drive 7.07, each lung's SI translation from its targets
// 6.96); the analysis then has each lung's figures.
TEST(AlignedDrive, Learn2RegCase12TheReadmeCommand) {
  LUNGMPS_REQUIRE_SHARED("learn2reg-lungct-012/case_012_exp.nii.gz");
  const auto d = test::shared_data() / "learn2reg-lungct-012";
  const auto out = test::scratch("aligned-l2r");
  ASSERT_EQ(make_run(out, "LABELS=" + (d / "case_012_exp.nii.gz").string() + " END_LABELS=" + (d / "case_012_insp.nii.gz").string() +
                              " LANDMARKS=" + (d / "case_012.csv").string() + " LANDMARKS_VOXELS=1 OPEN=superior OPEN_DEPTH_MM=30"),
            0)
      << test::slurp(out / "make.txt");
  const auto r = read_json(out / "compare/report.json");
  const double e = r["landmarks"]["error_mm"]["mean"];
  std::printf("learn2reg case 12, the README command: %.3f mm (no motion %.2f)\n", e, r["landmarks"]["no_motion_mm"]["mean"].get<double>());
  EXPECT_LE(e, 6.5);
  EXPECT_TRUE(r["landmarks"].contains("analysis_by_label"));
  EXPECT_TRUE(read_json(out / "split/segment.json")["results"]["lungs_split"].get<bool>());
  fs::remove_all(out);
}

// The predictive drive on sample_ct's label maps at 10 mm: the amplitude measured from the end labels
// (their lungs' volume change, 627.2 ml) and the same number given by hand (AMPLITUDE_ML=, the end
// labels then only compare's) give the same bits; the lungs slide in the cavity the population
// breathing model moves, to 4.28 mm (no motion 13.72). The phantom's own motion is one SI profile for
// the whole chest (nearly affine: the affine kinematics give 1.47 mm at 5 mm), where the model's
// columns hang the lungs' flanks from the wall above them, as DIR-Lab's real lungs move (docs/study.md).
TEST(PredictDrive, OneAmplitudeMeasuredOrGivenGivesTheSameBits) {
  const auto out = test::scratch("predict");
  const auto src = test::source_dir() / "sample_ct";
  const std::string start =
      "LABELS=" + (src / "exhale_labels.nii.gz").string() + " LANDMARKS=" + (src / "landmarks.csv").string() + " SPACING=10 DRIVE=predict";
  const auto a = out / "measured", b = out / "given";
  fs::create_directories(a);
  fs::create_directories(b);
  ASSERT_EQ(make_run(a, start + " END_LABELS=" + (src / "inhale_labels.nii.gz").string()), 0) << test::slurp(a / "make.txt");
  const auto amp = read_json(a / "predict/predict.json")["results"]["amplitude"];
  EXPECT_EQ(amp["kind"], "volume_change_ml");
  EXPECT_NEAR(amp["value"].get<double>(), 627.2, 0.1);
  ASSERT_EQ(make_run(b, start + " AMPLITUDE_ML=" + amp["value"].dump() + " COMPARE_LABELS=" + (src / "inhale_labels.nii.gz").string()), 0)
      << test::slurp(b / "make.txt");
  EXPECT_EQ(read_json(b / "predict/predict.json")["results"]["amplitude"]["source"], "given");
  EXPECT_EQ(test::slurp(a / "simulate/final.vtu"), test::slurp(b / "simulate/final.vtu"));
  const double e = landmark_error(a), none = read_json(a / "compare/report.json")["landmarks"]["no_motion_mm"]["mean"];
  std::printf("predictive drive on sample_ct's labels at 10 mm: %.3f mm (no motion %.2f)\n", e, none);
  EXPECT_NEAR(landmark_error(b), e, 1e-12);
  EXPECT_LT(e, 5.0);
  EXPECT_GT(none, 13);
  // The tumor, not moved itself, keeps its volume (airless tissue) and descends with the lung about
  // it, by its particles (compare's tumor_trajectory figures) as by the warped labels.
  const auto tu = read_json(a / "compare/report.json")["tumor"];
  std::printf("its tumor: particles' centroid shift %.2f mm in z (the phantom's %.2f), volume %+.2f %%; warped labels' shift %.2f mm\n",
              tu["centroid_shift_particles_mm"][2].get<double>(), tu["centroid_shift_end_mm"][2].get<double>(),
              100 * tu["volume_change_particles"].get<double>(), tu["centroid_shift_simulated_mm"][2].get<double>());
  EXPECT_LT(std::fabs(tu["volume_change_particles"].get<double>()), 0.02);
  EXPECT_LT(tu["centroid_shift_particles_mm"][2].get<double>(), -10);
  EXPECT_NEAR(tu["centroid_error_particles_norm_mm"].get<double>(), tu["centroid_error_norm_mm"].get<double>(), 2.0);
  // Neither amplitude nor an end state: refused before anything runs.
  EXPECT_NE(make_run(out, start), 0);
  EXPECT_NE(test::slurp(out / "make.txt").find("DRIVE=predict needs AMPLITUDE_ML="), std::string::npos) << test::slurp(out / "make.txt");
  fs::remove_all(out);
}

// A breathing trace for a whole cycle (TRACE=, time_s,volume_change_ml): the maps at its peak, the
// scene on the profile amplitude(t) / peak. The lungs' volume follows the trace: each lung's volume
// change (tumor_trajectory.csv: the determinant of the best affine fit of its particles' motion)
// at 0.3 and 0.9 s stands to that at the peak (0.6 s) as the trace's amplitude does, 200 and 300 of
// 627.2 ml, within 0.05 (measured 0.312 and 0.451-0.459 of 0.319 and 0.478: the tissue lags the wall a
// little on the way down), grows at the peak (0.12 at 10 mm: the affine fit of a lung sliding in
// its cavity reads below the model's ratio 0.154, the surfaces' own volume above it), and at the end,
// back at 0 ml, is back at the start within 1 %.
TEST(PredictDrive, ABreathingTraceForAWholeCycle) {
  const auto out = test::scratch("predict-trace");
  const auto src = test::source_dir() / "sample_ct";
  test::write_file(out / "trace.csv", "time_s,volume_change_ml\n0,0\n0.3,200\n0.6,627.2\n0.9,300\n1.2,0\n");
  ASSERT_EQ(make_run(out, "LABELS=" + (src / "exhale_labels.nii.gz").string() +
                              " SPACING=10 DRIVE=predict TRACE=" + (out / "trace.csv").string()),
            0)
      << test::slurp(out / "make.txt");
  const auto pr = read_json(out / "predict/predict.json")["results"];
  EXPECT_DOUBLE_EQ(pr["trace"]["peak_time_s"].get<double>(), 0.6);
  EXPECT_DOUBLE_EQ(pr["trace"]["end_s"].get<double>(), 1.2);
  double lungs_ml = 0;
  for (const auto& [name, l] : pr["lungs"].items()) lungs_ml += l["start_ml"].get<double>();
  // name -> the volume change at the rows nearest 0.3, 0.6 and 0.9 s, and at the end.
  const double times[3] = {0.3, 0.6, 0.9};
  std::map<std::string, std::array<double, 4>> at;
  std::map<std::string, std::array<double, 3>> nearest;
  std::istringstream csv(test::slurp(out / "simulate/tumor_trajectory.csv"));
  std::string line;
  std::getline(csv, line);
  while (std::getline(csv, line)) {
    const auto c = split_csv_line(line);
    if (c.size() < 11 || (c[2] != "right_lung" && c[2] != "left_lung")) continue;
    const double t = std::stod(c[0]), dv = std::stod(c[10]);
    if (!nearest.count(c[2])) nearest[c[2]] = {1e9, 1e9, 1e9};
    for (int q = 0; q < 3; ++q)
      if (std::fabs(t - times[q]) < nearest[c[2]][std::size_t(q)]) {
        nearest[c[2]][std::size_t(q)] = std::fabs(t - times[q]);
        at[c[2]][std::size_t(q)] = dv;
      }
    at[c[2]][3] = dv;
  }
  ASSERT_EQ(at.size(), 2u);
  for (const auto& [name, v] : at) {
    std::printf(
        "trace: %s volume change %.4f at the peak (the trace's %.4f), at 0.3 and 0.9 s %.3f and %.3f of it (the trace's %.3f and %.3f), "
        "%.4f at the end\n",
        name.c_str(), v[1], 627.2 / lungs_ml, v[0] / v[1], v[2] / v[1], 200 / 627.2, 300 / 627.2, v[3]);
    EXPECT_GT(v[1], 0.05) << name;
    EXPECT_NEAR(v[0] / v[1], 200 / 627.2, 0.05) << name;
    EXPECT_NEAR(v[2] / v[1], 300 / 627.2, 0.05) << name;
    EXPECT_NEAR(v[3], 0, 0.01) << name;
  }
  fs::remove_all(out);
}
