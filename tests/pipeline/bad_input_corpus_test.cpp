// The bad-input corpus: inputs a user may really hand a stage, made here by the test
// itself (no downloaded data). Every case must end with exit code 1, 2 or 3, within a time limit
// (no hang), with exactly one line on stderr (at --log-level error) that names the file, key or
// slice, and with no output that looks complete: no stage summary, no primary output, no temporary
// file left behind. The test prints a table of cases tried and handled per stage.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "particles/vtu_io.hpp"
#include "segmentation/image_io.hpp"
#include "solver_fixtures.hpp"
#include "test_env.hpp"

using namespace lungmps;
using namespace lungmps::seg;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Case {
  std::string stage;                                   // segment, voxelize, simulate, compare
  std::string what;                                    // what is wrong
  std::string args;                                    // the stage's arguments except --out
  std::string names;                                   // a text the error line must contain (file, key or slice)
  std::set<int> codes;                                 // accepted exit codes (all within 1..3)
  std::function<void(const fs::path& out)> prep = {};  // puts files into the output folder first
};

using test::slurp;
void spit(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

// The outputs that would tell a user or a Makefile that a stage finished.
const std::map<std::string, std::vector<std::string>> kComplete = {{"segment", {"labels.nii.gz", "segment.json", "segment_overview.png"}},
                                                                   {"voxelize", {"particles.vtu", "voxelize.json"}},
                                                                   {"align", {"alignment.json", "align.json"}},
                                                                   {"simulate", {"final.vtu", "simulate.json"}},
                                                                   {"compare", {"report.json", "compare.json", "landmark_errors.csv"}}};

// A MetaImage with a header written by hand and `data_bytes` bytes of data.
void write_mha(const fs::path& p, const std::string& header_lines, std::size_t data_bytes) {
  std::string s = "ObjectType = Image\n" + header_lines + "ElementDataFile = LOCAL\n";
  s += std::string(data_bytes, '\x01');
  spit(p, s);
}

}  // namespace

TEST(BadInputCorpus, EveryStageRefusesWithOneLineAndNoCompleteOutput) {
  const auto dir = test::scratch("corpus");
  const auto in = dir / "in";
  fs::create_directories(in);
  const fs::path src = test::source_dir();
  const std::string sample_ct = (src / "sample_ct/exhale_ct.nii.gz").string();
  const std::string sample_lab = (src / "sample_ct/exhale_labels.nii.gz").string();
  auto I = [&](const std::string& name) { return (in / name).string(); };

  // ---- images ----
  ImageGrid g;
  g.size = {16, 16, 12};
  g.spacing = {2, 2, 3};
  g.origin = {-16, -16, -18};
  CtVolume ct(g, 40);
  for (std::size_t i = 0; i < ct.data.size(); ++i) ct.data[i] = std::int16_t(i % 7 == 0 ? -1000 : 40);
  write_ct(I("small.nii"), ct);  // uncompressed: its header bytes can be edited
  const std::string nii = slurp(I("small.nii"));
  ASSERT_GT(nii.size(), 352u);
  spit(I("truncated.nii"), nii.substr(0, nii.size() / 2));
  spit(I("header_only.nii"), nii.substr(0, 348));
  {
    std::string s = nii;  // dim[1..3] = 32767: the header promises far more data than there is
    for (int k = 0; k < 3; ++k) {
      s[std::size_t(42 + 2 * k)] = '\xff';
      s[std::size_t(43 + 2 * k)] = '\x7f';
    }
    spit(I("huge_dims.nii"), s);
  }
  {
    std::string s = nii;  // the NIfTI magic "n+1" destroyed
    s.replace(344, 4, "xxxx");
    spit(I("bad_magic.nii"), s);
  }
  {
    std::string s = nii;  // sizeof_hdr = 0
    s.replace(0, 4, std::string(4, '\0'));
    spit(I("zero_sizeof.nii"), s);
  }
  {
    std::string s = nii;  // dim[0] = 2: a 2-D image
    s[40] = 2;
    s[41] = 0;
    spit(I("two_d.nii"), s);
  }
  const std::string gz = slurp(sample_ct);
  spit(I("truncated.nii.gz"), gz.substr(0, gz.size() / 3));
  {
    std::string s = gz;  // bytes flipped in the middle of the deflate stream
    for (std::size_t k = s.size() / 2; k < s.size() / 2 + 64; ++k) s[k] = char(~s[k]);
    spit(I("corrupt.nii.gz"), s);
  }
  spit(I("empty.nii.gz"), "");
  spit(I("text.nrrd"), "this is not an image\n");
  spit(I("garbage.mha"), std::string(300, '\x7f'));
  write_mha(in / "truncated.mha", "NDims = 3\nDimSize = 16 16 12\nElementType = MET_SHORT\n", 100);
  write_mha(in / "bad_dimsize.mha", "NDims = 3\nDimSize = 16 -3 x\nElementType = MET_SHORT\n", 100);
  write_mha(in / "flat.mha", "NDims = 2\nDimSize = 16 16\nElementType = MET_SHORT\n", 512);
  write_mha(in / "rgb.mha", "NDims = 3\nDimSize = 4 4 4\nElementNumberOfChannels = 3\nElementType = MET_SHORT\n", 384);
  write_mha(in / "one_slice.mha", "NDims = 3\nDimSize = 16 16 1\nElementType = MET_SHORT\n", 512);
  spit(I("missing_raw.mhd"), "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_SHORT\nElementDataFile = nothere.raw\n");
  {
    Volume<float> f(g, 40.f);
    f.data[17] = std::nanf("");
    write_float(I("nan.nii.gz"), f);
    Volume<float> half(g, 0.f);
    for (std::size_t i = 0; i < half.data.size(); ++i) half.data[i] = (i % 3 == 0) ? 1.5f : 0.f;
    write_float(I("fractional_labels.nii.gz"), half);
  }
  {
    CtVolume soft(g, 40);  // a body of soft tissue in air, no lungs
    for (std::size_t k = 0; k < g.size[2]; ++k)
      for (std::size_t j = 0; j < g.size[1]; ++j)
        for (std::size_t i = 0; i < g.size[0]; ++i) {
          const double x = double(i) - 7.5, y = double(j) - 7.5;
          soft.at(i, j, k) = std::int16_t(x * x + y * y > 36 ? -1000 : 40 + int((i * 7 + j * 3 + k) % 20));
        }
    write_ct(I("soft.nii.gz"), soft);
    write_ct(I("small.nrrd"), soft);
    const std::string n = slurp(I("small.nrrd"));
    spit(I("truncated.nrrd"), n.substr(0, n.size() * 2 / 3));
  }
  {
    LabelVolume none(g, 0);
    write_labels(I("no_lungs.nii.gz"), none);
    LabelVolume other(g, 9);
    write_labels(I("only_label9.nii.gz"), other);
    LabelVolume ones(g, 1);
    write_labels(I("all_label1.nii.gz"), ones);
    LabelVolume corner(g, 0);  // label 1 in one corner only, away from p.vtu's particles
    for (std::size_t k = 0; k < 4; ++k)
      for (std::size_t j = 0; j < 4; ++j)
        for (std::size_t i = 0; i < 4; ++i) corner.at(i, j, k) = 1;
    write_labels(I("label1_corner.nii.gz"), corner);
  }
  // ---- DICOM folders ----
  {
    ImageGrid dg = g;
    dg.size = {16, 16, 8};
    CtVolume d(dg);
    for (std::size_t i = 0; i < d.data.size(); ++i) d.data[i] = std::int16_t(-1000 + 3 * (i % 500));
    write_dicom_series(I("dcm_gap"), d, "1.2.826.0.1.3680043.2.1125.10");
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(in / "dcm_gap")) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    fs::remove(files[4]);
    write_dicom_series(I("dcm_two"), d, "1.2.826.0.1.3680043.2.1125.11");
    write_dicom_series(I("dcm_two_b"), d, "1.2.826.0.1.3680043.2.1125.12");
    for (const auto& e : fs::directory_iterator(in / "dcm_two_b"))
      fs::copy(e.path(), in / "dcm_two" / ("b_" + e.path().filename().string()));
    write_dicom_series(I("dcm_mr"), d, "1.2.826.0.1.3680043.2.1125.13", "MR");
    write_dicom_series(I("dcm_dup"), d, "1.2.826.0.1.3680043.2.1125.14");
    ImageGrid g1 = dg;
    g1.size[2] = 1;
    CtVolume one(g1);
    one.data.assign(d.data.begin(), d.data.begin() + long(dg.size[0] * dg.size[1]));
    write_dicom_series(I("dcm_dup_one"), one, "1.2.826.0.1.3680043.2.1125.14");
    for (const auto& e : fs::directory_iterator(in / "dcm_dup_one"))
      fs::copy(e.path(), in / "dcm_dup" / ("again_" + e.path().filename().string()));
    write_dicom_series(I("dcm_single"), one, "1.2.826.0.1.3680043.2.1125.15");
    fs::create_directories(in / "dcm_empty");
    fs::create_directories(in / "dcm_text");
    spit(in / "dcm_text" / "readme.txt", "no DICOM here\n");
  }
  // ---- parameter files ----
  spit(I("params_malformed.json"), "{\"air_threshold_hu\": -400,");
  spit(I("params_unknown.json"), R"({"air_treshold_hu": -400})");
  spit(I("params_type.json"), R"({"air_threshold_hu": "low"})");
  spit(I("params_range.json"), R"({"air_threshold_hu": 5000})");
  spit(I("params_array.json"), "[1, 2, 3]");
  // ---- particles ----
  const auto good = test::block(4, 4, 4, 5.0);
  write_particles_vtu(I("p.vtu"), good);
  {
    auto bad = good;
    bad.x[5] = std::nan("");
    write_particles_vtu(I("nan_position.vtu"), bad);
    auto badv = good;
    badv.volume_mm3[3] = -1;
    write_particles_vtu(I("negative_volume.vtu"), badv);
    auto dup = good;  // particle 1 moved onto particle 0
    dup.x[1] = dup.x[0];
    dup.y[1] = dup.y[0];
    dup.z[1] = dup.z[0];
    write_particles_vtu(I("coincident.vtu"), dup);
    write_points_vtu(I("missing_arrays.vtu"), good.x, good.y, good.z,
                     {VtuArray{"id", 1, {}, {}, {}, std::vector<std::int64_t>(good.size(), 0)}});
    const std::string v = slurp(I("p.vtu"));
    spit(I("truncated.vtu"), v.substr(0, v.size() / 2));
    spit(I("garbage.vtu"), std::string(4096, 'Z'));
    spit(I("empty.vtu"), "");
    spit(I("not_a_grid.vtu"), "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\"><PolyData></PolyData></VTKFile>\n");
    auto other = test::block(3, 3, 3, 5.0);
    write_particles_vtu(I("other_count.vtu"), other);
  }
  // ---- scenes ----
  const json base = {{"schema_version", 1},
                     {"formulation", {{"type", "mps_song"}}},
                     {"integrator", {{"type", "symplectic_euler"}}},
                     {"time", {{"end_s", 0.02}}},
                     {"materials", {{"lung", test::material(780, 0.3, 960)}}},
                     {"loads", json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, 0, -9.81}}}})}};
  std::vector<std::pair<std::string, json>> scene_cases;
  auto scene_with = [&](const std::string& file, const std::function<void(json&)>& edit) {
    json s = base;
    edit(s);
    spit(in / file, s.dump(2));
  };
  scene_with("scene_ok.json", [](json&) {});
  scene_with("scene_target.json", [](json& s) {
    s["loads"] = json::array({{{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"labels", {1}}}});
  });
  scene_with("scene_nu05.json", [](json& s) { s["materials"]["lung"]["poisson_ratio"] = 0.5; });
  scene_with("scene_nu07.json", [](json& s) { s["materials"]["lung"]["poisson_ratio"] = 0.7; });
  scene_with("scene_E0.json", [](json& s) { s["materials"]["lung"]["youngs_modulus_pa"] = 0; });
  scene_with("scene_Eneg.json", [](json& s) { s["materials"]["lung"]["youngs_modulus_pa"] = -780; });
  scene_with("scene_rho0.json", [](json& s) { s["materials"]["lung"]["density_kg_m3"] = 0; });
  scene_with("scene_time_neg.json", [](json& s) { s["time"]["end_s"] = -1; });
  scene_with("scene_type.json", [](json& s) { s["time"]["end_s"] = "long"; });
  scene_with("scene_unknown_key.json", [](json& s) { s["materails"] = s["materials"]; });
  scene_with("scene_unknown_material_key.json", [](json& s) { s["materials"]["lung"]["youngs_modulus"] = 780; });
  scene_with("scene_no_schema.json", [](json& s) { s.erase("schema_version"); });
  scene_with("scene_schema2.json", [](json& s) { s["schema_version"] = 2; });
  scene_with("scene_formulation.json", [](json& s) { s["formulation"]["type"] = "sph"; });
  scene_with("scene_integrator.json", [](json& s) { s["integrator"]["type"] = "euler"; });
  scene_with("scene_load.json", [](json& s) { s["loads"][0]["type"] = "gravity"; });
  scene_with("scene_dt.json", [](json& s) { s["integrator"]["dt_s"] = 1.0; });
  scene_with("scene_no_material.json", [](json& s) { s["materials"]["lung"]["labels"] = {2}; });
  scene_with("scene_frame_neg.json", [](json& s) { s["output"] = {{"frame_interval_s", -0.1}}; });
  scene_with("scene_blowup.json", [](json& s) {  // the bottom layer held, the body pulled down hard
    s["loads"][0]["acceleration_m_s2"] = {0, 0, -1e7};
    s["constraints"] =
        json::array({{{"type", "fixed"}, {"components", "xyz"}, {"box_min_mm", {-1e3, -1e3, -1e3}}, {"box_max_mm", {1e3, 1e3, 3}}}});
    s["time"]["end_s"] = 1.0;
  });
  spit(I("scene_malformed.json"), "{\"schema_version\": 1, \"time\": {\"end_s\": 0.1}");
  spit(I("scene_inf.json"), base.dump().replace(base.dump().find("0.02"), 4, "1e999"));
  spit(I("scene_empty.json"), "");
  // ---- CSV files ----
  spit(I("markers_outside.csv"), "name,x_mm,y_mm,z_mm\nS6,500,0,0\n");
  spit(I("markers_text.csv"), "name,x_mm,y_mm,z_mm\nS6,abc,0,0\n");
  spit(I("markers_short.csv"), "S6,1,2\n");
  spit(I("landmarks_text.csv"), "p1,1,2,3,4,5,six\n");
  spit(I("landmarks_short.csv"), "p1,1,2,3,4,5\n");
  spit(I("landmarks_ok.csv"), "p1,1,2,3,4,5,6\n");
  spit(I("landmarks_nan.csv"), "p1,1,2,3,nan,5,6\n");
  spit(I("trajectories_text.csv"), "time_s,marker,dx_mm,dy_mm,dz_mm\n0.1,M1,x,0,0\n");
  spit(I("align_not.json"), R"({"labels": []})");
  spit(I("align_flat.json"),
       R"({"format": "lungmps-alignment", "version": 1, "labels": [{"label": 1, "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 0]],
      "translation_mm": [0, 0, 0], "centre_mm": [0, 0, 0]}]})");
  spit(I("align_null.json"),
       R"({"format": "lungmps-alignment", "version": 1, "labels": [{"label": 1, "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
      "translation_mm": [0, null, 0], "centre_mm": [0, 0, 0]}]})");
  spit(I("align_other.json"),
       R"({"format": "lungmps-alignment", "version": 1, "labels": [{"label": 2, "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
      "translation_mm": [0, 0, 0], "centre_mm": [0, 0, 0]}]})");
  spit(I("align_params_bad.json"), R"({"robust_mm": -1})");
  fs::create_directories(in / "sim_empty");
  // A real simulation of p.vtu, for the compare cases and a checkpoint to spoil.
  ASSERT_EQ(test::run((test::bin_dir() / "lungmps-simulate").string() + " --particles " + I("p.vtu") + " --scene " + I("scene_ok.json") +
                      " --max-steps 5 --threads 1 --out " + I("sim_ok") + " 2>/dev/null"),
            0);
  ASSERT_EQ(test::run((test::bin_dir() / "lungmps-simulate").string() + " --particles " + I("p.vtu") + " --scene " + I("scene_ok.json") +
                      " --threads 1 --out " + I("sim_done") + " 2>/dev/null"),
            0);
  const std::string fin = I("sim_done/final.vtu");

  const std::string ok_scene = I("scene_ok.json");
  const std::string p = I("p.vtu");
  std::vector<Case> cases = {
      // segment
      {"segment", "missing CT file", "--ct " + I("nothere.nii.gz"), "nothere.nii.gz", {2}},
      {"segment", "truncated NIfTI", "--ct " + I("truncated.nii"), "truncated.nii", {2}},
      {"segment", "NIfTI header only", "--ct " + I("header_only.nii"), "header_only.nii", {2}},
      {"segment", "NIfTI dims larger than the data", "--ct " + I("huge_dims.nii"), "huge_dims.nii", {2}},
      {"segment", "NIfTI magic destroyed", "--ct " + I("bad_magic.nii"), "bad_magic.nii", {2}},
      {"segment", "NIfTI sizeof_hdr 0", "--ct " + I("zero_sizeof.nii"), "zero_sizeof.nii", {2}},
      {"segment", "2-D NIfTI", "--ct " + I("two_d.nii"), "two_d.nii", {2}},
      {"segment", "truncated .nii.gz", "--ct " + I("truncated.nii.gz"), "truncated.nii.gz", {2}},
      {"segment", "corrupt deflate stream", "--ct " + I("corrupt.nii.gz"), "corrupt.nii.gz", {2}},
      {"segment", "empty file", "--ct " + I("empty.nii.gz"), "empty.nii.gz", {2}},
      {"segment", "text named .nrrd", "--ct " + I("text.nrrd"), "text.nrrd", {2}},
      {"segment", "garbage .mha", "--ct " + I("garbage.mha"), "garbage.mha", {2}},
      {"segment", "truncated MetaImage", "--ct " + I("truncated.mha"), "truncated.mha", {2}},
      {"segment", "MetaImage bad DimSize", "--ct " + I("bad_dimsize.mha"), "bad_dimsize.mha", {2}},
      {"segment", "2-D MetaImage", "--ct " + I("flat.mha"), "flat.mha", {2}},
      {"segment", "one-slice volume", "--ct " + I("one_slice.mha"), "one_slice.mha", {2}},
      {"segment", "3-component image", "--ct " + I("rgb.mha"), "rgb.mha", {2}},
      {"segment", "MetaImage data file missing", "--ct " + I("missing_raw.mhd"), "missing_raw.mhd", {2}},
      {"segment", "NaN voxels", "--ct " + I("nan.nii.gz"), "nan.nii.gz", {2}},
      {"segment", "label map given as CT", "--ct " + sample_lab, "exhale_labels.nii.gz", {2}},
      {"segment", "CT without lungs", "--ct " + I("soft.nii.gz"), "lungs", {3}},
      {"segment", "truncated NRRD", "--ct " + I("truncated.nrrd"), "truncated.nrrd", {2}},
      {"segment", "DICOM missing slice", "--ct " + I("dcm_gap"), "slice gap", {2}},
      {"segment", "DICOM duplicated slice", "--ct " + I("dcm_dup"), "duplicates the slice position", {2}},
      {"segment", "DICOM two series", "--ct " + I("dcm_two"), "1.2.826.0.1.3680043.2.1125.12", {2}},
      {"segment", "DICOM unknown --series", "--ct " + I("dcm_two") + " --series 1.2.3", "1.2.3", {2}},
      {"segment", "DICOM modality MR", "--ct " + I("dcm_mr"), "modality MR", {2}},
      {"segment", "DICOM single slice", "--ct " + I("dcm_single"), "slice", {2}},
      {"segment", "empty folder", "--ct " + I("dcm_empty"), "dcm_empty", {2}},
      {"segment", "folder without DICOM", "--ct " + I("dcm_text"), "dcm_text", {2}},
      {"segment",
       "params malformed JSON",
       "--ct " + sample_ct + " --params " + I("params_malformed.json"),
       "params_malformed.json",
       {1, 2}},
      {"segment", "params unknown key", "--ct " + sample_ct + " --params " + I("params_unknown.json"), "air_treshold_hu", {1}},
      {"segment", "params wrong type", "--ct " + sample_ct + " --params " + I("params_type.json"), "air_threshold_hu", {1}},
      {"segment", "params out of range", "--ct " + sample_ct + " --params " + I("params_range.json"), "air_threshold_hu", {1}},
      {"segment", "params not an object", "--ct " + sample_ct + " --params " + I("params_array.json"), "params_array.json", {1}},
      {"segment", "tumor seed malformed", "--ct " + sample_ct + " --tumor-seed 1,b,3", "tumor-seed", {1}},
      {"segment", "tumor seed outside", "--ct " + sample_ct + " --tumor-seed 1e4,0,0", "tumor-seed", {1, 2}},
      {"segment", "tumor mask missing", "--ct " + sample_ct + " --tumor-mask " + I("nothere.nii.gz"), "nothere.nii.gz", {2}},
      {"segment", "unknown option", "--ct " + sample_ct + " --tumour-seed 1,2,3", "tumour-seed", {1}},
      // voxelize
      {"voxelize", "missing label map", "--labels " + I("nothere.nii.gz"), "nothere.nii.gz", {2}},
      {"voxelize", "truncated label map", "--labels " + I("truncated.nii.gz"), "truncated.nii.gz", {2}},
      {"voxelize", "corrupt label map", "--labels " + I("corrupt.nii.gz"), "corrupt.nii.gz", {2}},
      {"voxelize", "label map without lungs", "--labels " + I("no_lungs.nii.gz"), "no_lungs.nii.gz", {2, 3}},
      {"voxelize", "label map with only label 9", "--labels " + I("only_label9.nii.gz") + " --keep 1,2", "only_label9.nii.gz", {1, 2, 3}},
      {"voxelize", "fractional labels", "--labels " + I("fractional_labels.nii.gz"), "fractional_labels.nii.gz", {2}},
      {"voxelize", "CT given as labels", "--labels " + sample_ct, "exhale_ct.nii.gz", {2}},
      {"voxelize", "2-D label map", "--labels " + I("flat.mha"), "flat.mha", {2}},
      {"voxelize", "marker outside the body", "--labels " + sample_lab + " --markers " + I("markers_outside.csv"), "S6", {2}},
      {"voxelize", "marker not a number", "--labels " + sample_lab + " --markers " + I("markers_text.csv"), "markers_text.csv", {2}},
      {"voxelize", "marker line short", "--labels " + sample_lab + " --markers " + I("markers_short.csv"), "markers_short.csv", {2}},
      {"voxelize", "marker file missing", "--labels " + sample_lab + " --markers " + I("nothere.csv"), "nothere.csv", {2}},
      {"voxelize", "spacing NaN", "--labels " + sample_lab + " --spacing-mm nan", "spacing-mm", {1}},
      {"voxelize", "spacing negative", "--labels " + sample_lab + " --spacing-mm -5", "spacing-mm", {1}},
      {"voxelize", "unknown label rule", "--labels " + sample_lab + " --label-rule mean", "label-rule", {1}},
      // simulate
      {"simulate", "missing particle file", "--particles " + I("nothere.vtu") + " --scene " + ok_scene, "nothere.vtu", {2}},
      {"simulate", "NaN particle position", "--particles " + I("nan_position.vtu") + " --scene " + ok_scene, "nan_position.vtu", {2}},
      {"simulate",
       "negative particle volume",
       "--particles " + I("negative_volume.vtu") + " --scene " + ok_scene,
       "negative_volume.vtu",
       {2}},
      {"simulate", "two particles at one place", "--particles " + I("coincident.vtu") + " --scene " + ok_scene, "coincident.vtu", {2}},
      {"simulate", "particle arrays missing", "--particles " + I("missing_arrays.vtu") + " --scene " + ok_scene, "label", {2}},
      {"simulate", "truncated .vtu", "--particles " + I("truncated.vtu") + " --scene " + ok_scene, "truncated.vtu", {2}},
      {"simulate", "garbage .vtu", "--particles " + I("garbage.vtu") + " --scene " + ok_scene, "garbage.vtu", {2}},
      {"simulate", "empty .vtu", "--particles " + I("empty.vtu") + " --scene " + ok_scene, "empty.vtu", {2}},
      {"simulate", "PolyData, not a grid", "--particles " + I("not_a_grid.vtu") + " --scene " + ok_scene, "not_a_grid.vtu", {2}},
      {"simulate", "missing scene", "--particles " + p + " --scene " + I("nothere.json"), "nothere.json", {2}},
      {"simulate", "scene malformed JSON", "--particles " + p + " --scene " + I("scene_malformed.json"), "scene_malformed.json", {1, 2}},
      {"simulate", "scene empty", "--particles " + p + " --scene " + I("scene_empty.json"), "scene_empty.json", {1, 2}},
      {"simulate", "nu = 0.5", "--particles " + p + " --scene " + I("scene_nu05.json"), "poisson_ratio", {1}},
      {"simulate", "nu = 0.7", "--particles " + p + " --scene " + I("scene_nu07.json"), "poisson_ratio", {1}},
      {"simulate", "E = 0", "--particles " + p + " --scene " + I("scene_E0.json"), "youngs_modulus_pa", {1}},
      {"simulate", "E < 0", "--particles " + p + " --scene " + I("scene_Eneg.json"), "youngs_modulus_pa", {1}},
      {"simulate", "density 0", "--particles " + p + " --scene " + I("scene_rho0.json"), "density_kg_m3", {1}},
      {"simulate", "negative end time", "--particles " + p + " --scene " + I("scene_time_neg.json"), "end_s", {1}},
      {"simulate", "end time 1e999", "--particles " + p + " --scene " + I("scene_inf.json"), "scene_inf.json", {1}},
      {"simulate", "wrong type", "--particles " + p + " --scene " + I("scene_type.json"), "end_s", {1}},
      {"simulate", "unknown key", "--particles " + p + " --scene " + I("scene_unknown_key.json"), "materails", {1}},
      {"simulate", "unknown material key", "--particles " + p + " --scene " + I("scene_unknown_material_key.json"), "youngs_modulus", {1}},
      {"simulate", "no schema_version", "--particles " + p + " --scene " + I("scene_no_schema.json"), "schema_version", {1}},
      {"simulate", "schema_version 2", "--particles " + p + " --scene " + I("scene_schema2.json"), "schema_version", {1}},
      {"simulate", "unknown formulation", "--particles " + p + " --scene " + I("scene_formulation.json"), "sph", {1}},
      {"simulate", "unknown integrator", "--particles " + p + " --scene " + I("scene_integrator.json"), "euler", {1}},
      {"simulate", "unknown load", "--particles " + p + " --scene " + I("scene_load.json"), "gravity", {1}},
      {"simulate", "dt above the limit", "--particles " + p + " --scene " + I("scene_dt.json"), "dt_s", {1}},
      {"simulate", "a label without material", "--particles " + p + " --scene " + I("scene_no_material.json"), "label", {1, 2}},
      {"simulate", "negative frame interval", "--particles " + p + " --scene " + I("scene_frame_neg.json"), "frame_interval_s", {1}},
      {"simulate", "blow-up", "--particles " + p + " --scene " + I("scene_blowup.json"), "step", {3}},
      {"simulate",
       "target labels missing",
       "--particles " + p + " --scene " + ok_scene + " --target-labels " + I("nothere.nii.gz"),
       "nothere.nii.gz",
       {1, 2}},
      {"simulate",
       "start labels without target labels",
       "--particles " + p + " --scene " + ok_scene + " --start-labels " + sample_lab,
       "start-labels",
       {1}},
      {"simulate",
       "alignment not an alignment file",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --alignment " +
           I("align_not.json"),
       "align_not.json",
       {2}},
      {"simulate",
       "alignment that flattens the body (det 0)",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --alignment " +
           I("align_flat.json"),
       "align_flat.json",
       {2}},
      {"simulate",
       "alignment with a null translation",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --alignment " +
           I("align_null.json"),
       "align_null.json",
       {2}},
      {"simulate",
       "alignment without the pulled label",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --alignment " +
           I("align_other.json"),
       "align_other.json",
       {2}},
      {"simulate",
       "alignment missing",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --alignment " +
           I("nothere.json"),
       "nothere.json",
       {2}},
      // align
      {"align",
       "missing start labels",
       "--start-labels " + I("nothere.nii.gz") + " --end-labels " + I("all_label1.nii.gz"),
       "nothere.nii.gz",
       {2}},
      {"align",
       "truncated end labels",
       "--start-labels " + I("all_label1.nii.gz") + " --end-labels " + I("truncated.nii"),
       "truncated.nii",
       {2}},
      {"align",
       "no label in common",
       "--start-labels " + I("all_label1.nii.gz") + " --end-labels " + I("only_label9.nii.gz") + " --labels 1",
       "share none",
       {2}},
      {"align",
       "parameter out of range",
       "--start-labels " + I("all_label1.nii.gz") + " --end-labels " + I("all_label1.nii.gz") + " --params " + I("align_params_bad.json"),
       "robust_mm",
       {1}},
      {"align",
       "landmarks malformed",
       "--start-labels " + sample_lab + " --end-labels " + sample_lab + " --landmarks " + I("landmarks_text.csv"),
       "landmarks_text.csv",
       {2}},
      {"simulate",
       "start labels missing",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --start-labels " +
           I("nothere.nii.gz"),
       "nothere.nii.gz",
       {1, 2}},
      {"simulate",
       "start labels without the pulled label",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --start-labels " +
           I("only_label9.nii.gz"),
       "only_label9.nii.gz",
       {2}},
      {"simulate",
       "start labels the particles did not come from",
       "--particles " + p + " --scene " + I("scene_target.json") + " --target-labels " + I("all_label1.nii.gz") + " --start-labels " +
           I("label1_corner.nii.gz"),
       "label1_corner.nii.gz",
       {2}},
      {"simulate",
       "resume from a corrupt checkpoint",
       "--particles " + p + " --scene " + ok_scene + " --resume",
       "checkpoint",
       {2},
       [&](const fs::path& out) {
         fs::create_directories(out);
         spit(out / "checkpoint.bin", std::string(100, 'k'));
       }},
      {"simulate",
       "resume from a truncated checkpoint",
       "--particles " + p + " --scene " + ok_scene + " --resume",
       "checkpoint",
       {2},
       [&](const fs::path& out) {
         fs::create_directories(out);
         const std::string c = slurp(in / "sim_ok" / "checkpoint.bin");
         spit(out / "checkpoint.bin", c.substr(0, c.size() / 2));
       }},
      {"simulate",
       "resume with another particle file",
       "--particles " + I("other_count.vtu") + " --scene " + ok_scene + " --resume",
       "checkpoint",
       {2},
       [&](const fs::path& out) {
         fs::create_directories(out);
         fs::copy(in / "sim_ok" / "checkpoint.bin", out / "checkpoint.bin");
       }},
      {"simulate", "unknown pair-kernel build", "--particles " + p + " --scene " + ok_scene + " --pair-kernels sse9", "sse9", {1}},
      {"simulate", "max-steps negative", "--particles " + p + " --scene " + ok_scene + " --max-steps -3", "max-steps", {1}},
      // compare
      {"compare", "missing initial", "--initial " + I("nothere.vtu") + " --final " + fin, "nothere.vtu", {2}},
      {"compare", "missing final", "--initial " + p + " --final " + I("nothere.vtu"), "nothere.vtu", {2}},
      {"compare", "neither --final nor --sim", "--initial " + p, "final", {1}},
      {"compare", "sim folder without final.vtu", "--initial " + p + " --sim " + I("sim_empty"), "final.vtu", {2}},
      {"compare", "final of another particle set", "--initial " + p + " --final " + I("other_count.vtu"), "other_count.vtu", {2}},
      {"compare", "garbage final", "--initial " + p + " --final " + I("garbage.vtu"), "garbage.vtu", {2}},
      {"compare",
       "landmark not a number",
       "--initial " + p + " --final " + fin + " --landmarks " + I("landmarks_text.csv"),
       "landmarks_text.csv",
       {2}},
      {"compare",
       "landmark line short",
       "--initial " + p + " --final " + fin + " --landmarks " + I("landmarks_short.csv"),
       "landmarks_short.csv",
       {2}},
      {"compare",
       "landmark NaN",
       "--initial " + p + " --final " + fin + " --landmarks " + I("landmarks_nan.csv"),
       "landmarks_nan.csv",
       {2}},
      {"compare", "landmarks missing", "--initial " + p + " --final " + fin + " --landmarks " + I("nothere.csv"), "nothere.csv", {2}},
      {"compare",
       "voxel landmarks without start labels",
       "--initial " + p + " --final " + fin + " --landmarks " + I("landmarks_ok.csv") + " --landmarks-voxels",
       "start-labels",
       {1}},
      {"compare",
       "end labels truncated",
       "--initial " + p + " --final " + fin + " --end-labels " + I("truncated.nii.gz"),
       "truncated.nii.gz",
       {2}},
      {"compare", "end labels are a CT", "--initial " + p + " --final " + fin + " --end-labels " + sample_ct, "exhale_ct.nii.gz", {2}},
      {"compare",
       "trajectory not a number",
       "--initial " + p + " --sim " + I("sim_done") + " --trajectories " + I("trajectories_text.csv"),
       "trajectories_text.csv",
       {2}},
  };

  struct Tally {
    int tried = 0, handled = 0;
  };
  std::map<std::string, Tally> tally;
  int k = 0;
  for (const auto& c : cases) {
    ++k;
    const fs::path out = dir / ("out" + std::to_string(k));
    const fs::path err = dir / ("err" + std::to_string(k) + ".txt");
    const std::string cmd = "timeout 120 " + (test::bin_dir() / ("lungmps-" + c.stage)).string() + " " + c.args +
                            " --threads 1 --log-level error --out " + out.string() + " > /dev/null 2> " + err.string();
    if (c.prep) c.prep(out);
    const int rc = test::run(cmd);
    const std::string e = slurp(err);
    std::vector<std::string> lines;
    {
      std::istringstream is(e);
      for (std::string l; std::getline(is, l);)
        if (!l.empty()) lines.push_back(l);
    }
    bool ok = true;
    auto fail = [&](const std::string& why) {
      ok = false;
      ADD_FAILURE() << c.stage << " / " << c.what << ": " << why << "\n  command: " << cmd << "\n  stderr: " << e;
    };
    if (rc == 124) fail("hung (killed after 120 s)");
    else if (!c.codes.count(rc)) fail("exit code " + std::to_string(rc));
    if (lines.size() != 1) fail(std::to_string(lines.size()) + " lines on stderr, one expected");
    else if (lines[0].find(c.names) == std::string::npos) fail("the line does not name '" + c.names + "'");
    if (fs::exists(out)) {
      for (const auto& f : fs::recursive_directory_iterator(out)) {
        const std::string name = f.path().filename().string();
        if (name.rfind(".tmp-", 0) == 0) fail("temporary file left: " + f.path().string());
        for (const auto& done : kComplete.at(c.stage))
          if (name == done) fail("complete-looking output written: " + f.path().string());
      }
    }
    auto& t = tally[c.stage];
    ++t.tried;
    t.handled += ok;
  }
  std::printf("bad-input corpus: stage, inputs tried, handled (exit 1-3, one named line, no complete output)\n");
  int tried = 0, handled = 0;
  for (const auto& [stage, t] : tally) {
    std::printf("  %-9s %3d %3d\n", stage.c_str(), t.tried, t.handled);
    tried += t.tried;
    handled += t.handled;
  }
  std::printf("  %-9s %3d %3d\n", "all", tried, handled);
  EXPECT_EQ(handled, tried);
  if (!HasFailure()) fs::remove_all(dir);
}
