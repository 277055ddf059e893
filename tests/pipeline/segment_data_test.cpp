// lungmps-segment on real data (TCIA, elastix, DIR-Lab), the registration of masks, and the
// stage's command line: bad input, a tumor mask in another frame, DICOM series in any order.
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
#include "segment_test_util.hpp"

using namespace lungmps;
using namespace lungmps::seg;
namespace fs = std::filesystem;

using namespace lungmps::segtest;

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
