// Segmentation on the shared real data (skipped when ../shared/data is absent) and the
// lungmps-segment command line on bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "particles/error.hpp"
#include "pipeline/stage/csv.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/register.hpp"
#include "segmentation/rtstruct.hpp"
#include "particles/voxelize.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/segment_lungs.hpp"
#include "test_env.hpp"
#include "shared_runs.hpp"

using namespace lungmps;
using namespace lungmps::seg;
namespace fs = std::filesystem;

namespace {
nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}
std::string segment_bin() { return (test::bin_dir() / "lungmps-segment").string(); }
// A small CT (24 x 20 x 12 voxels, 1.5 x 1.5 x 3 mm) with a sawtooth of HU, shifted by `phase` voxels.
CtVolume small_ct(std::size_t phase) {
  ImageGrid g;
  g.size = {24, 20, 12};
  g.spacing = {1.5, 1.5, 3.0};
  g.origin = {-10, -20, -300};
  CtVolume ct(g);
  for (std::size_t i = 0; i < ct.data.size(); ++i) ct.data[i] = std::int16_t(-1000 + 7 * ((i + phase) % 300));
  return ct;
}
}  // namespace

// The TCIA series segmented with --tumor-seed 45,200,-201 (the shared run tcia_seed).
TEST(SegmentRealData, TciaDicomLungsAirwaysAndTumorFromSeed) {
  LUNGMPS_REQUIRE_SHARED("tcia-lung-dx-a0001/dicom");
  const auto out = test::shared_run("tcia_seed");
  const auto j = read_json(out / "segment.json");
  const auto& L = j["results"]["labels"];
  std::printf("TCIA: right %.0f ml, left %.0f ml, airways %.1f ml, tumor %.1f ml, wall %.1f s\n",
              L["right_lung"]["volume_ml"].get<double>(), L["left_lung"]["volume_ml"].get<double>(),
              L["airways"]["volume_ml"].get<double>(), L["tumor"]["volume_ml"].get<double>(), j["wall_time_s"].get<double>());
  for (const char* lung : {"right_lung", "left_lung"}) {
    EXPECT_GE(L[lung]["volume_ml"].get<double>(), 1000.0) << lung;
    EXPECT_LE(L[lung]["volume_ml"].get<double>(), 4000.0) << lung;
  }
  EXPECT_GT(L["right_lung"]["centroid_mm"][0].get<double>(), L["left_lung"]["centroid_mm"][0].get<double>() - 1e9);
  // LPS: the right lung has the smaller x.
  EXPECT_LT(L["right_lung"]["centroid_mm"][0].get<double>(), L["left_lung"]["centroid_mm"][0].get<double>());
  EXPECT_GT(L["airways"]["volume_ml"].get<double>(), 5.0);
  EXPECT_LT(L["airways"]["volume_ml"].get<double>(), 250.0);
  // The mass: a few to tens of ml, around the seed, not spread into the chest wall.
  const double tv = L["tumor"]["volume_ml"].get<double>();
  EXPECT_GT(tv, 2.0);
  EXPECT_LT(tv, 150.0);
  const auto& bb = L["tumor"]["bbox_mm"];
  for (int a = 0; a < 3; ++a) EXPECT_LT(bb[1][a].get<double>() - bb[0][a].get<double>(), 90.0) << "axis " << a;
  const double seed[3] = {45, 200, -201};
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(L["tumor"]["centroid_mm"][a].get<double>(), seed[a], 30.0) << "axis " << a;
}

TEST(SegmentRealData, ElastixRightLungAgainstReferenceMask) {
  LUNGMPS_REQUIRE_SHARED("elastix-3dct-lung/3DCT_lung_baseline_small.mha");
  const auto d = test::shared_data() / "elastix-3dct-lung";
  const auto ct = read_ct((d / "3DCT_lung_baseline_small.mha").string());
  const auto res = segment_thorax(ct, SegmentParams{}, std::nullopt, nullptr, [](const std::string&) {});
  const auto ref = read_labels((d / "3DCT_lung_baseline_mask.mha").string());
  // One physical frame: our labels resampled onto the reference grid.
  const auto ours = resample_nearest(res.labels, ref.grid);
  LabelVolume right = select_label(ours, 1), refm = select_label(ref, 0);
  const double dsc = dice(right, 1, refm, 1);
  const auto sd = surface_distance(right, 1, refm, 1);
  std::printf("elastix right lung: Dice %.4f, mean surface distance %.3f mm, p95 %.2f mm\n", dsc, sd.mean_mm, sd.p95_mm);
  EXPECT_GE(dsc, 0.95);
  EXPECT_LE(sd.mean_mm, 1.5);
}

// DIR-Lab case 1: a cropped 4D-CT clipped to [-944, -124] HU (air reads -944, little air outside
// the body, the lungs cut at the top and bottom). The thresholds come from the histogram; both
// lungs are found in both phases, the right one on the patient's right, and their union agrees with
// a threshold mask made here: below -500 HU, the largest region, holes filled, minus the trachea's
// and outside air's clipped value (-944).
TEST(SegmentRealData, DirLabCase1BothPhasesFromTheHistogram) {
  LUNGMPS_REQUIRE_SHARED("dirlab-4dct-case1/case1_exhale_ct.nii.gz");
  for (const char* phase : {"exhale", "inhale"}) {
    const auto ct = read_ct((test::shared_data() / ("dirlab-4dct-case1/case1_" + std::string(phase) + "_ct.nii.gz")).string());
    const auto res = segment_thorax(ct, SegmentParams{}, std::nullopt, nullptr, [](const std::string&) {});
    const auto rep = label_report(res.labels);
    ASSERT_TRUE(rep.contains("right_lung") && rep.contains("left_lung")) << phase;
    const double vr = rep["right_lung"]["volume_ml"].get<double>(), vl = rep["left_lung"]["volume_ml"].get<double>();
    EXPECT_GE(vr, 700.0) << phase;
    EXPECT_GE(vl, 700.0) << phase;
    EXPECT_LT(rep["right_lung"]["centroid_mm"][0].get<double>(), rep["left_lung"]["centroid_mm"][0].get<double>()) << phase;
    EXPECT_LT(res.intensities.air_peak_hu, -920) << phase;
    EXPECT_GT(res.intensities.lung_peak_hu, -880) << phase;
    // The reference union.
    LabelVolume dark(ct.grid);
    for (std::size_t i = 0; i < dark.data.size(); ++i) dark.data[i] = ct.data[i] < -500;
    const auto cc = connected_components(dark);
    LabelVolume big(ct.grid);
    for (std::size_t i = 0; i < big.data.size(); ++i) big.data[i] = cc.labels.data[i] == 1;
    big = fill_holes(big);
    LabelVolume ref(ct.grid), ours(ct.grid);
    for (std::size_t i = 0; i < ref.data.size(); ++i) {
      ref.data[i] = big.data[i] && ct.data[i] > -940;
      ours.data[i] = (res.labels.data[i] == 1 || res.labels.data[i] == 2) && ct.data[i] > -940;
    }
    const double d = dice(ours, 1, ref, 1);
    std::printf(
        "DIR-Lab case 1 %s: right %.0f ml, left %.0f ml, airways %.1f ml; air peak %.0f HU, lung peak %.0f HU, "
        "Otsu %.0f HU; union Dice against the threshold mask %.4f\n",
        phase, vr, vl, rep.contains("airways") ? rep["airways"]["volume_ml"].get<double>() : 0.0, res.intensities.air_peak_hu,
        res.intensities.lung_peak_hu, res.intensities.otsu_hu, d);
    EXPECT_GE(d, 0.95) << phase;
  }
}

// DIR-Lab's own landmark files (x y z, 1-based voxel indices, one file per phase), mapped through
// each CT's index-to-physical transform, are the millimetre CSV's points; bad files are refused
// naming the file and line.
TEST(SegmentRealData, DirLabLandmarkFilesAsTheyCome) {
  LUNGMPS_REQUIRE_SHARED("dirlab-4dct-case1/case1_T50_exhale_xyz_1based.txt");
  const auto d = test::shared_data() / "dirlab-4dct-case1";
  const auto g0 = read_ct((d / "case1_exhale_ct.nii.gz").string()).grid, g1 = read_ct((d / "case1_inhale_ct.nii.gz").string()).grid;
  auto pairs = read_dirlab_pairs((d / "case1_T50_exhale_xyz_1based.txt").string(), (d / "case1_T00_inhale_xyz_1based.txt").string());
  const auto mm = read_point_pairs_csv((d / "case1_landmarks_mm.csv").string());
  ASSERT_EQ(pairs.size(), mm.size());
  double worst = 0;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto a = g0.to_physical(pairs[k].a[0], pairs[k].a[1], pairs[k].a[2]),
               b = g1.to_physical(pairs[k].b[0], pairs[k].b[1], pairs[k].b[2]);
    for (int c = 0; c < 3; ++c)
      worst =
          std::max({worst, std::fabs(a[std::size_t(c)] - mm[k].a[std::size_t(c)]), std::fabs(b[std::size_t(c)] - mm[k].b[std::size_t(c)])});
  }
  std::printf("DIR-Lab landmark files: %zu pairs, largest difference from the mm CSV %.4f mm\n", pairs.size(), worst);
  EXPECT_LT(worst, 0.01);
  const auto out = test::scratch("dirlabtxt");
  std::ofstream(out / "a.txt") << "1 2 3\n4 5 6\n";
  std::ofstream(out / "b.txt") << "1 2 3\n";
  std::ofstream(out / "c.txt") << "1 2 3\n0 5 6\n";
  std::ofstream(out / "e.txt") << "1 2\n4 5 6\n";
  auto fails_with = [&](const std::string& a, const std::string& b, const std::string& what) {
    try {
      read_dirlab_pairs((out / a).string(), (out / b).string());
      ADD_FAILURE() << a << " " << b << ": accepted";
    } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what(); }
  };
  fails_with("a.txt", "b.txt", "1 landmarks where");
  fails_with("a.txt", "c.txt", "c.txt:2: index 0.000000 is below 1");
  fails_with("e.txt", "a.txt", "e.txt:1: expected three numbers");
  const auto ok = read_dirlab_pairs((out / "a.txt").string(), (out / "a.txt").string());
  EXPECT_EQ(ok[1].name, "p002");
  EXPECT_DOUBLE_EQ(ok[1].a[2], 5.0);
  fs::remove_all(out);
}

// lungmps-register's masks-only path: a ball of 30 mm and one of 34 mm (on a grid of its own,
// shifted by half a voxel): the demons on their signed distances move the start surface by 4 mm
// outwards, radially, within a voxel's fraction.
TEST(Register, MasksOnlyMovesASphereOntoALargerOne) {
  ImageGrid g;
  g.size = {48, 48, 48};
  g.spacing = {2, 2, 2};
  g.origin = {-47, -47, -47};
  ImageGrid g2 = g;
  for (auto& o : g2.origin) o += 1.0;
  auto ball = [](const ImageGrid& gr, double r) {
    LabelVolume m(gr);
    for (std::size_t k = 0; k < gr.size[2]; ++k)
      for (std::size_t j = 0; j < gr.size[1]; ++j)
        for (std::size_t i = 0; i < gr.size[0]; ++i) {
          const auto p = gr.to_physical(double(i), double(j), double(k));
          m.at(i, j, k) = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) <= r;
        }
    return m;
  };
  RegisterParams p;
  const auto res = register_masks(ball(g, 30), ball(g2, 34), p, [](const std::string&) {});
  double radial = 0, tangential = 0;
  int n = 0;
  for (int t = 0; t < 200; ++t) {
    // Points on the 30 mm sphere (a spiral).
    const double z = -1 + (t + 0.5) / 100.0, ph = t * 2.399963;
    const double rr = std::sqrt(1 - z * z);
    const Vec3d d{rr * std::cos(ph), rr * std::sin(ph), z};
    const Vec3d x{30 * d[0], 30 * d[1], 30 * d[2]};
    const auto u = sample_vector(res.u_mm, x);
    const double ur = u[0] * d[0] + u[1] * d[1] + u[2] * d[2];
    radial += ur;
    tangential += std::sqrt(std::max(0.0, u[0] * u[0] + u[1] * u[1] + u[2] * u[2] - ur * ur));
    ++n;
  }
  std::printf(
      "masks-only registration of a 30 mm ball onto a 34 mm ball: radial %.3f mm, tangential %.3f mm (mean over the surface); "
      "distance difference near the surface %.3f -> %.3f mm\n",
      radial / n, tangential / n, res.mean_abs_intensity_before, res.mean_abs_intensity_after);
  EXPECT_NEAR(radial / n, 4.0, 0.5);
  EXPECT_LT(tangential / n, 0.5);
  EXPECT_LT(res.mean_abs_intensity_after, 0.25 * res.mean_abs_intensity_before);
}

TEST(SegmentCli, BadInputGivesOneLineAndNoOutput) {
  const auto out = test::scratch("segbad");
  // Missing file.
  EXPECT_EQ(test::run(segment_bin() + " --ct /nonexistent.nii.gz --out " + out.string() + " 2>/dev/null"), 2);
  EXPECT_FALSE(fs::exists(out / "labels.nii.gz"));
  EXPECT_FALSE(fs::exists(out / "segment.json"));
  // Missing --out.
  EXPECT_EQ(test::run(segment_bin() + " --ct x.nii.gz 2>/dev/null"), 1);
  // Unknown parameter key.
  {
    std::ofstream(out / "p.json") << R"({"air_treshold_hu": -400})";
    EXPECT_EQ(test::run(segment_bin() + " --ct x --params " + (out / "p.json").string() + " --out " + out.string() + " 2>" +
                        (out / "err.txt").string()),
              1);
    std::ifstream e(out / "err.txt");
    std::string all((std::istreambuf_iterator<char>(e)), {});
    EXPECT_NE(all.find("air_treshold_hu"), std::string::npos) << all;
  }
  // A label map is not a CT.
  ImageGrid g;
  g.size = {8, 8, 8};
  LabelVolume lab(g, 1);
  write_labels((out / "mask.nii.gz").string(), lab);
  EXPECT_EQ(test::run(segment_bin() + " --ct " + (out / "mask.nii.gz").string() + " --out " + (out / "o").string() + " 2>/dev/null"), 2);
  EXPECT_FALSE(fs::exists(out / "o" / "labels.nii.gz"));
  // A CT without lungs (all soft tissue): numerical failure, no labels.
  CtVolume soft(g, 40);
  write_ct((out / "soft.nii.gz").string(), soft);
  soft.data[0] = -1000;
  write_ct((out / "soft.nii.gz").string(), soft);
  EXPECT_EQ(test::run(segment_bin() + " --ct " + (out / "soft.nii.gz").string() + " --out " + (out / "o2").string() + " 2>/dev/null"), 3);
  EXPECT_FALSE(fs::exists(out / "o2" / "labels.nii.gz"));
  fs::remove_all(out);
}

TEST(SegmentCli, TumorMaskIsResampledIntoTheCtFrame) {
  const auto out = test::scratch("segmask");
  const auto truth = read_labels((test::source_dir() / "sample_ct/exhale_labels.nii.gz").string());
  // The tumor on a grid of its own: half the spacing, shifted origin (nearest-neighbour resampling).
  ImageGrid g = truth.grid;
  for (int a = 0; a < 3; ++a) {
    g.spacing[std::size_t(a)] *= 0.5;
    g.size[std::size_t(a)] *= 2;
    g.origin[std::size_t(a)] -= 0.25 * truth.grid.spacing[std::size_t(a)];
  }
  const auto mask = select_label(resample_nearest(truth, g), 4);
  write_labels((out / "tumor.nii.gz").string(), mask);
  ASSERT_EQ(test::run(segment_bin() + " --ct " + (test::source_dir() / "sample_ct/exhale_ct.nii.gz").string() + " --tumor-mask " +
                      (out / "tumor.nii.gz").string() + " --out " + (out / "o").string() + " 2>/dev/null"),
            0);
  const auto lab = read_labels((out / "o/labels.nii.gz").string());
  const double d = dice(lab, 4, truth, 4);
  std::printf("tumor from a mask on another grid: Dice %.4f\n", d);
  EXPECT_GE(d, 0.98);
  // The MetaImage copy for ParaView holds the same labels in the same frame.
  const auto mha = read_labels((out / "o/labels.mha").string());
  EXPECT_EQ(mha.data, lab.data);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(mha.grid.origin[std::size_t(a)], lab.grid.origin[std::size_t(a)], 1e-4);
    EXPECT_NEAR(mha.grid.spacing[std::size_t(a)], lab.grid.spacing[std::size_t(a)], 1e-6);
  }
  for (int a = 0; a < 9; ++a) EXPECT_NEAR(mha.grid.direction[std::size_t(a)], lab.grid.direction[std::size_t(a)], 1e-6);
  fs::remove_all(out);
}

// DICOM input: a series whose file names are not in slice order is read in position order with
// its frame; a missing slice, a duplicated slice, two series in one folder and a non-CT modality
// are refused with a line that names the problem.
TEST(SegmentCli, DicomSeriesOrderGapsDuplicatesSeriesAndModality) {
  const auto out = test::scratch("dicom");
  const CtVolume ct = small_ct(0);
  const ImageGrid& g = ct.grid;
  const auto d = out / "series";
  write_dicom_series(d.string(), ct, "1.2.826.0.1.3680043.2.1125.1");
  // Reverse the file names: the order must come from the positions.
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(d)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (std::size_t k = 0; k < files.size(); ++k) fs::rename(files[k], d / ("x" + std::to_string(100 - k) + ".dcm"));
  CtReadInfo info;
  const auto back = read_ct(d.string(), "", &info);
  EXPECT_EQ(info.slices, 12u);
  ASSERT_EQ(back.grid.size, g.size);
  EXPECT_NEAR(back.grid.spacing[2], 3.0, 1e-6);
  EXPECT_NEAR(back.grid.origin[2], -300, 1e-4);
  EXPECT_EQ(back.at(5, 7, 9), ct.at(5, 7, 9));
  auto fails_with = [&](const fs::path& dir, const std::string& what) {
    try {
      read_ct(dir.string());
      ADD_FAILURE() << dir << ": accepted";
    } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what(); }
  };
  // Missing slice.
  const auto gap = out / "gap";
  fs::create_directories(gap);
  for (const auto& e : fs::directory_iterator(d)) fs::copy(e.path(), gap / e.path().filename());
  fs::remove(gap / "x95.dcm");
  fails_with(gap, "slice is missing");
  // Duplicated slice: the same slice written again under another instance UID.
  const auto dup = out / "dup";
  write_dicom_series(dup.string(), ct, "1.2.826.0.1.3680043.2.1125.2");
  {
    CtVolume one = ct;
    ImageGrid g1 = g;
    g1.size[2] = 1;
    one.grid = g1;
    one.data.resize(g.size[0] * g.size[1]);
    write_dicom_series((out / "dup1").string(), one, "1.2.826.0.1.3680043.2.1125.2");
    fs::copy(out / "dup1/slice_0000.dcm", dup / "extra.dcm");
  }
  fails_with(dup, "duplicates");
  // Two series in one folder, and --series to pick one.
  const auto two = out / "two";
  write_dicom_series(two.string(), ct, "1.2.826.0.1.3680043.2.1125.3");
  {
    CtVolume other = ct;
    for (auto& x : other.data) x = 40;
    write_dicom_series((out / "tmp2").string(), other, "1.2.826.0.1.3680043.2.1125.4");
    for (const auto& e : fs::directory_iterator(out / "tmp2")) fs::copy(e.path(), two / ("b_" + e.path().filename().string()));
  }
  fails_with(two, "holds 2 DICOM series");
  EXPECT_EQ(read_ct(two.string(), "1.2.826.0.1.3680043.2.1125.4").at(3, 3, 3), 40);
  // Not a CT.
  const auto mr = out / "mr";
  write_dicom_series(mr.string(), ct, "", "MR");
  fails_with(mr, "modality MR");
  fs::remove_all(out);
}

// DICOM RT in: the seed-grown tumor of the TCIA series written as an RTSTRUCT by a real writer
// (plastimatch convert, referencing the series) and read back with --tumor-rtstruct lands on the
// same voxels (Dice >= 0.99); an ROI that does not exist is refused listing the ROIs, and the same
// RTSTRUCT on a CT of another Frame of Reference is refused naming both.
TEST(SegmentRealData, TciaTumorFromAnRtstructPlastimatchWrote) {
  LUNGMPS_REQUIRE_SHARED("tcia-lung-dx-a0001/dicom");
  if (std::system("command -v plastimatch > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "plastimatch is not installed (scripts/install-deps.sh installs it)";
  const auto out = test::scratch("rtstruct");
  const auto dicom = test::shared_data() / "tcia-lung-dx-a0001/dicom";
  const auto seed_run = test::shared_run("tcia_seed");  // the series segmented with --tumor-seed 45,200,-201
  const auto seeded = read_labels((seed_run / "labels.nii.gz").string());
  fs::create_directories(out / "prefix");
  write_labels((out / "prefix/GTV.nii.gz").string(), select_label(seeded, 4));
  ASSERT_EQ(test::run("plastimatch convert --input-prefix " + (out / "prefix").string() + " --referenced-ct " + dicom.string() +
                      " --output-dicom " + (out / "rt").string() + " > /dev/null 2>&1"),
            0);
  std::string rt;
  for (const auto& e : fs::directory_iterator(out / "rt"))
    if (e.path().filename().string().rfind("rtss", 0) == 0) rt = e.path().string();
  ASSERT_FALSE(rt.empty()) << "plastimatch wrote no rtss_*.dcm";
  const auto rs = read_rtstruct(rt);
  ASSERT_EQ(rs.rois.size(), 1u);
  EXPECT_EQ(rs.rois[0].name, "GTV");
  ASSERT_EQ(test::run(segment_bin() + " --ct " + dicom.string() + " --tumor-rtstruct " + rt + " --out " + (out / "rts").string() +
                      " 2>/dev/null"),
            0);
  const auto back = read_labels((out / "rts/labels.nii.gz").string());
  const double d = dice(back, 4, seeded, 4);
  std::printf("TCIA tumor through plastimatch's RTSTRUCT (%zu contours): Dice %.4f against the seed-grown tumor\n",
              rs.rois[0].contours.size(), d);
  EXPECT_GE(d, 0.99);
  // An ROI that is not there.
  const auto err = out / "err.txt";
  EXPECT_EQ(test::run(segment_bin() + " --ct " + dicom.string() + " --tumor-rtstruct " + rt + " --roi PTV --out " + (out / "bad").string() +
                      " 2>" + err.string()),
            2);
  EXPECT_NE(test::slurp(err).find("no ROI named 'PTV' (ROIs: 'GTV')"), std::string::npos) << test::slurp(err);
  EXPECT_FALSE(fs::exists(out / "bad/labels.nii.gz"));
  // Another scan's frame: sample_ct as a DICOM series of its own.
  write_dicom_series((out / "other").string(), read_ct((test::source_dir() / "sample_ct/exhale_ct.nii.gz").string()),
                     "1.2.826.0.1.3680043.2.1125.9");
  EXPECT_EQ(test::run(segment_bin() + " --ct " + (out / "other").string() + " --tumor-rtstruct " + rt + " --out " +
                      (out / "bad2").string() + " 2>" + err.string()),
            2);
  EXPECT_NE(test::slurp(err).find("Frame of Reference"), std::string::npos) << test::slurp(err);
  EXPECT_FALSE(fs::exists(out / "bad2/labels.nii.gz"));

  // DICOM RT out: a short run (8 mm, the seeds' radial load) and compare with the DICOM series as
  // --start-ct write the lungs and tumor at the start and the simulated end state as RTSTRUCTs that
  // reference the series. plastimatch (a real reader) turns every ROI back into a mask on the
  // series' grid that matches lungmps's own labels (Dice >= 0.99; >= 0.9 asked); lungmps's own
  // reader and rasteriser give back exactly the same voxels.
  const auto bin = [](const char* b) { return (test::bin_dir() / b).string(); };
  ASSERT_EQ(test::run(bin("lungmps-voxelize") + " --labels " + (seed_run / "labels.nii.gz").string() + " --spacing-mm 8 --out " +
                      (out / "vox").string() + " 2>/dev/null"),
            0);
  ASSERT_EQ(test::run(bin("lungmps-simulate") + " --particles " + (out / "vox/particles.vtu").string() + " --scene " +
                      (test::source_dir() / "pipeline/scenes/seed001_inspiration.json").string() + " --out " + (out / "sim").string() +
                      " 2>/dev/null"),
            0);
  ASSERT_EQ(test::run(bin("lungmps-compare") + " --initial " + (out / "vox/particles.vtu").string() + " --sim " + (out / "sim").string() +
                      " --start-labels " + (seed_run / "labels.nii.gz").string() + " --start-ct " + dicom.string() + " --out " +
                      (out / "cmp").string() + " 2>/dev/null"),
            0);
  const auto deformed = read_labels((out / "cmp/deformed_start_labels.nii.gz").string());
  for (const char* state : {"start", "simulated"}) {
    const auto file = out / "cmp" / ("rtstruct_" + std::string(state) + ".dcm");
    const auto& own = std::string(state) == "start" ? seeded : deformed;
    const auto mine = read_rtstruct(file.string());
    ASSERT_EQ(mine.rois.size(), 3u) << state;
    EXPECT_EQ(mine.frame_of_reference_uid, read_series_ref(dicom.string()).frame_of_reference_uid);
    // pydicom (a second DICOM reader, as a planning system's import): the structure set references
    // the series slice by slice, and every contour lies in the plane of the slice it names.
    const auto py = out / ("pydicom_" + std::string(state) + ".txt");
    EXPECT_EQ(test::run("/usr/bin/python3 " + (test::source_dir() / "tests/pipeline/check_rtstruct.py").string() + " " + file.string() +
                        " " + dicom.string() + " Lung_R,Lung_L,GTV > " + py.string() + " 2>&1"),
              0)
        << test::slurp(py);
    std::printf("%s", test::slurp(py).c_str());
    const auto pm = out / ("pm_" + std::string(state));
    ASSERT_EQ(test::run("plastimatch convert --input " + file.string() + " --referenced-ct " + dicom.string() + " --output-prefix " +
                        pm.string() + " --prefix-format nii.gz > /dev/null 2>&1"),
              0)
        << state;
    const std::pair<const char*, std::uint8_t> rois[] = {{"Lung_R", 1}, {"Lung_L", 2}, {"GTV", 4}};
    for (const auto& [name, l] : rois) {
      const auto m = read_labels((pm / (std::string(name) + ".nii.gz")).string());
      ASSERT_EQ(m.grid.size, own.grid.size) << name;
      const double d_pm = dice(m, 1, own, l);
      const auto it = std::find_if(mine.rois.begin(), mine.rois.end(), [&](const RtRoi& r) { return r.name == name; });
      ASSERT_NE(it, mine.rois.end()) << name;
      const double d_own = dice(rasterize_roi(*it, own.grid), 1, own, l);
      std::printf("RTSTRUCT %s %s: %zu contours; plastimatch's mask Dice %.4f, lungmps's reader %.4f against lungmps's labels\n", state,
                  name, it->contours.size(), d_pm, d_own);
      EXPECT_GE(d_pm, 0.99) << state << " " << name;
      EXPECT_EQ(d_own, 1.0) << state << " " << name;
    }
  }
  fs::remove_all(out);
}

// The contours of a label map, slice by slice along the voxel edges, rasterised back by voxel
// centres give the same voxels: a ring (a hole), two voxels touching at a corner only, a one-voxel
// island.
TEST(Rtstruct, LabelContoursRasteriseBackExactly) {
  ImageGrid g;
  g.size = {12, 10, 3};
  g.spacing = {0.8, 0.7, 2.5};
  g.origin = {-10, 5, 100};
  LabelVolume v(g);
  for (std::size_t j = 2; j < 8; ++j)
    for (std::size_t i = 2; i < 9; ++i) v.at(i, j, 0) = (i > 3 && i < 7 && j > 3 && j < 6) ? 0 : 3;  // a ring
  v.at(1, 1, 1) = 3;
  v.at(2, 2, 1) = 3;   // diagonal neighbours
  v.at(10, 8, 2) = 3;  // an island
  RtRoi roi;
  roi.name = "test";
  roi.contours = label_contours(v, 3);
  // The ring: outer loop and hole; the corner pair: one loop or two (either linking at the shared
  // corner bounds the same centres); the island: one.
  EXPECT_GE(roi.contours.size(), 4u);
  EXPECT_LE(roi.contours.size(), 5u);
  const auto back = rasterize_roi(roi, g);
  std::size_t n = 0;
  for (std::size_t q = 0; q < v.data.size(); ++q) {
    EXPECT_EQ(back.data[q], v.data[q] == 3 ? 1 : 0) << "voxel " << q;
    n += v.data[q] == 3;
  }
  EXPECT_EQ(n, 42u - 6u + 2u + 1u);
  // Each contour lies in one slice, on voxel corners (half a spacing from the centres).
  for (const auto& c : roi.contours) {
    const auto k = g.to_index(c.front())[2];
    for (const auto& p : c) {
      const auto idx = g.to_index(p);
      EXPECT_NEAR(idx[2], k, 1e-9);
      EXPECT_NEAR(idx[0] - std::floor(idx[0]), 0.5, 1e-9);
      EXPECT_NEAR(idx[1] - std::floor(idx[1]), 0.5, 1e-9);
    }
  }
}

// A 4-D CT (issue 20): one DICOM folder of one series per phase, ordered by the phase tag (not by
// UIDs, file names or the folder's order), and a 4-D NIfTI; lungmps-phases splits either into the
// same 3-D phases voxel for voxel, starting where --first says; what no tag orders is refused.
TEST(FourDct, PhasesFromADicomFolderByTheirTagAndFromA4dNiftiVoxelForVoxel) {
  const auto out = test::scratch("fourd");
  std::vector<CtVolume> phases;
  for (std::size_t k = 0; k < 3; ++k) phases.push_back(small_ct(31 * k));
  const ImageGrid& g = phases[0].grid;
  auto write_folder = [&](const fs::path& dir, const std::vector<std::vector<std::pair<std::string, std::string>>>& tags) {
    DicomSeriesSpec spec;
    spec.study_uid = "1.2.826.0.1.3680043.2.1125.50";
    spec.frame_uid = "1.2.826.0.1.3680043.2.1125.51";
    for (std::size_t k = 0; k < tags.size(); ++k) {
      spec.series_uid = "1.2.826.0.1.3680043.2.1125.6" + std::to_string(9 - k);  // UIDs sort in reverse
      spec.file_prefix = "z" + std::to_string(9 - k) + "_";
      spec.tags = tags[k];
      write_dicom_series(dir.string(), phases[k % phases.size()], spec);
    }
  };
  // Phases 0, 1, 2 by their Temporal Position Identifier; by a percentage in the description only.
  write_folder(out / "by_tag", {{{"0020|0100", "1"}}, {{"0020|0100", "2"}}, {{"0020|0100", "3"}}});
  write_folder(out / "by_description",
               {{{"0008|103e", "CT 4D T=0%"}}, {{"0008|103e", "CT 4D T=33.3 %"}}, {{"0008|103e", "CT 4D T=66.7%"}}});
  for (const char* folder : {"by_tag", "by_description"}) {
    const auto scan = scan_phases((out / folder).string());
    EXPECT_EQ(scan.kind, "dicom-series");
    ASSERT_EQ(scan.phases.size(), 3u) << folder;
    std::size_t seen = 0;
    read_phases((out / folder).string(), scan, [&](std::size_t k, const CtVolume& v) {
      ASSERT_EQ(v.grid.size, g.size);
      EXPECT_EQ(v.data, phases[k].data) << folder << " phase " << k;
      ++seen;
    });
    EXPECT_EQ(seen, 3u);
    std::printf("%s: ordered by %s\n", folder, scan.order_by.c_str());
  }
  EXPECT_NE(scan_phases((out / "by_tag").string()).order_by.find("Temporal Position Identifier"), std::string::npos);
  EXPECT_NE(scan_phases((out / "by_description").string()).order_by.find("Series Description"), std::string::npos);

  write_ct_4d((out / "ct_4d.nii.gz").string(), phases, 0.5);
  const auto scan4 = scan_phases((out / "ct_4d.nii.gz").string());
  EXPECT_EQ(scan4.kind, "4d-volume");
  ASSERT_EQ(scan4.phases.size(), 3u);
  read_phases((out / "ct_4d.nii.gz").string(), scan4, [&](std::size_t k, const CtVolume& v) {
    EXPECT_EQ(v.data, phases[k].data) << "4-D NIfTI phase " << k;
    EXPECT_NEAR(v.grid.origin[2], -300, 1e-4);
  });

  // The stage: --first 1 makes the file's phase 1 the cycle's phase 0, for both inputs.
  const std::string bin = (test::bin_dir() / "lungmps-phases").string();
  for (const auto& src : {out / "by_tag", out / "ct_4d.nii.gz"}) {
    const auto dir = out / ("split_" + src.filename().string());
    ASSERT_EQ(test::run(bin + " --ct4d " + src.string() + " --first 1 --out " + dir.string() + " 2>/dev/null"), 0) << src;
    for (int k = 0; k < 3; ++k) {
      char name[32];
      std::snprintf(name, sizeof name, "phase_%02d_ct.nii", k);
      EXPECT_EQ(read_ct((dir / name).string()).data, phases[std::size_t(k + 1) % 3].data) << src << " " << name;
    }
    EXPECT_EQ(read_json(dir / "phases.json")["results"]["count"], 3);
  }
  ASSERT_EQ(test::run(bin + " --ct4d " + (out / "by_tag").string() + " --count > " + (out / "count.txt").string() + " 2>/dev/null"), 0);
  EXPECT_EQ(test::slurp(out / "count.txt"), "3\n");

  // Refused, naming what is wrong, nothing written.
  write_ct((out / "one_phase.nii.gz").string(), phases[0]);
  write_folder(out / "untagged", {{}, {}});
  write_folder(out / "same_value", {{{"0020|0100", "1"}}, {{"0020|0100", "1"}}});
  write_folder(out / "one_series", {{{"0020|0100", "1"}}});
  {
    ImageGrid h = g;
    h.size = {24, 20, 10};
    CtVolume small(h);
    for (std::size_t i = 0; i < small.data.size(); ++i) small.data[i] = std::int16_t(-1000 + (i % 400));
    write_folder(out / "other_grid", {{{"0020|0100", "1"}}});
    DicomSeriesSpec spec;
    spec.series_uid = "1.2.826.0.1.3680043.2.1125.77";
    spec.file_prefix = "other_";
    spec.tags = {{"0020|0100", "2"}};
    write_dicom_series((out / "other_grid").string(), small, spec);
  }
  const std::pair<const char*, const char*> bad[] = {
      {"one_phase.nii.gz", "a 3-D volume (one phase)"}, {"untagged", "no phase tag orders them"},
      {"same_value", "no phase tag orders them"},       {"one_series", "holds one CT series"},
      {"other_grid", "not the phases of one 4-D CT"},   {"missing", "no such file"}};
  for (const auto& [name, what] : bad) {
    const auto dir = out / (std::string("refused_") + name);
    const int rc = test::run(bin + " --ct4d " + (out / name).string() + " --out " + dir.string() + " 2> " + (out / "err.txt").string());
    EXPECT_EQ(rc, 2) << name;
    EXPECT_NE(test::slurp(out / "err.txt").find(what), std::string::npos) << name << ": " << test::slurp(out / "err.txt");
    EXPECT_FALSE(fs::exists(dir / "phase_00_ct.nii")) << name;
    EXPECT_FALSE(fs::exists(dir / "phases.json")) << name;
  }
  fs::remove_all(out);
}
