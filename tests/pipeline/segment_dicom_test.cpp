// DICOM RT and 4-D CT: a tumor from an RTSTRUCT plastimatch wrote, label contours rasterised back,
// and a breathing cycle's phases from one DICOM folder by their tags and from a 4-D NIfTI.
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

// A 4-D CT: one DICOM folder of one series per phase, ordered by the phase tag (not by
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
