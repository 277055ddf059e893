// lungmps-voxelize on sample_ct and on the shared Learn2Reg mask.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "particles/vtu_io.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/metrics.hpp"
#include "test_env.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

namespace {
nlohmann::json run_voxelize(const std::string& labels, double spacing, const std::string& name, const std::string& extra = "") {
  const auto out = test::scratch(name);
  const std::string cmd = (test::bin_dir() / "lungmps-voxelize").string() + " --labels " + labels + " --spacing-mm " +
                          std::to_string(spacing) + " --out " + out.string() + " " + extra + " 2>" + (out / "err.txt").string();
  EXPECT_EQ(test::run(cmd), 0) << cmd;
  std::ifstream f(out / "voxelize.json");
  auto j = nlohmann::json::parse(f);
  j["out"] = out.string();
  return j;
}
}  // namespace

TEST(VoxelizeStage, SampleCtAt5mmKeepsTheVolume) {
  const auto j = run_voxelize((test::source_dir() / "sample_ct/exhale_labels.nii.gz").string(), 5, "vox-sample");
  const auto& r = j["results"];
  std::printf("sample_ct exhale 5 mm: %zu particles, volume ratio %.4f\n", r["particles"].get<std::size_t>(),
              r["volume_ratio"].get<double>());
  EXPECT_NEAR(r["volume_ratio"].get<double>(), 1.0, 0.03);
  EXPECT_GT(r["particles"].get<std::size_t>(), 10000u);
  EXPECT_LT(r["particles"].get<std::size_t>(), 60000u);
  for (const char* l : {"right_lung", "left_lung", "tumor"}) {
    ASSERT_TRUE(r["labels"].contains(l)) << l;
    EXPECT_NEAR(r["labels"][l]["volume_ratio"].get<double>(), 1.0, l == std::string("tumor") ? 0.15 : 0.03) << l;
  }
  const auto ps = read_particles_vtu(j["out"].get<std::string>() + "/particles.vtu");
  EXPECT_EQ(ps.size(), r["particles"].get<std::size_t>());
  fs::remove_all(j["out"].get<std::string>());
}

TEST(VoxelizeStage, Learn2RegMaskAt5And2mm) {
  LUNGMPS_REQUIRE_SHARED("learn2reg-lungct-012/case_012_exp.nii.gz");
  const auto path = (test::shared_data() / "learn2reg-lungct-012/case_012_exp.nii.gz").string();
  for (double s : {5.0, 2.0}) {
    const auto j = run_voxelize(path, s, "vox-l2r");
    const auto& r = j["results"];
    std::printf("learn2reg exp %.0f mm: %zu particles, volume ratio %.4f, wall %.2f s\n", s, r["particles"].get<std::size_t>(),
                r["volume_ratio"].get<double>(), j["wall_time_s"].get<double>());
    EXPECT_NEAR(r["volume_ratio"].get<double>(), 1.0, 0.03);
    fs::remove_all(j["out"].get<std::string>());
  }
}

TEST(VoxelizeStage, BadInputIsRefusedWithoutOutput) {
  const auto out = test::scratch("vox-bad");
  const std::string bin = (test::bin_dir() / "lungmps-voxelize").string();
  const std::string lab = (test::source_dir() / "sample_ct/exhale_labels.nii.gz").string();
  EXPECT_EQ(test::run(bin + " --labels " + lab + " --keep 7 --out " + out.string() + " 2>/dev/null"), 1);
  EXPECT_EQ(test::run(bin + " --labels " + lab + " --spacing-mm 1 --out " + out.string() + " 2>/dev/null"), 1);
  EXPECT_EQ(test::run(bin + " --labels " + lab + " --spacing-mm 0.2 --allow-upsample --out " + out.string() + " 2>/dev/null"), 1);
  EXPECT_EQ(test::run(bin + " --labels " + (test::source_dir() / "sample_ct/exhale_ct.nii.gz").string() + " --out " + out.string() +
                      " 2>/dev/null"),
            2);
  { std::ofstream(out / "m.csv") << "name,x_mm,y_mm,z_mm\nS6,500,0,0\n"; }
  EXPECT_EQ(test::run(bin + " --labels " + lab + " --markers " + (out / "m.csv").string() + " --out " + out.string() + " 2>/dev/null"), 2);
  EXPECT_FALSE(fs::exists(out / "particles.vtu"));
  EXPECT_FALSE(fs::exists(out / "voxelize.json"));
  fs::remove_all(out);
}

// The frame is checked: a label map whose label 1 (right lung) lies on the patient's left of label
// 2 (+x in LPS) is voxelized with a warning that names the file and both centroids; the usual
// order gives none. The maps are MetaImages written here (header + raw bytes).
TEST(VoxelizeStage, WarnsWhenLabelOneLiesOnThePatientsLeft) {
  const auto out = test::scratch("vox-side");
  auto write_mha = [&](const fs::path& p, bool swapped) {
    const int nx = 20, ny = 8, nz = 8;
    std::string data(std::size_t(nx * ny * nz), '\0');
    for (int k = 1; k < nz - 1; ++k)
      for (int j = 1; j < ny - 1; ++j)
        for (int i = 1; i < nx - 1; ++i) {
          if (i == nx / 2 || i == nx / 2 - 1) continue;  // a gap between the two "lungs"
          const bool low_x = i < nx / 2;                 // smaller x: the patient's right
          data[std::size_t(i + nx * (j + ny * k))] = char(low_x != swapped ? 1 : 2);
        }
    std::ofstream f(p, std::ios::binary);
    f << "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nOffset = -50 -20 -20\n"
         "TransformMatrix = 1 0 0 0 1 0 0 0 1\nElementSpacing = 5 5 5\nDimSize = "
      << nx << " " << ny << " " << nz << "\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
      << data;
  };
  for (bool swapped : {false, true}) {
    const auto p = out / (swapped ? "swapped.mha" : "usual.mha");
    write_mha(p, swapped);
    const auto o = out / (swapped ? "s" : "u");
    ASSERT_EQ(test::run((test::bin_dir() / "lungmps-voxelize").string() + " --labels " + p.string() + " --spacing-mm 5 --out " +
                        o.string() + " 2>" + (out / "err.txt").string()),
              0)
        << test::slurp(out / "err.txt");
    const auto err = test::slurp(out / "err.txt");
    EXPECT_EQ(err.find("lies on the patient's left") != std::string::npos, swapped) << err;
    if (swapped) { EXPECT_NE(err.find(p.string()), std::string::npos) << err; }
  }
  fs::remove_all(out);
}

// Tissue that reaches the edge of the image is open by default (surface = 2: the scan cut it) and an
// ordinary surface with --image-border closed; a box of tissue filling the image along x shows both.
TEST(VoxelizeStage, ImageBorderOpenOrClosed) {
  const auto out = test::scratch("vox-border");
  const int nx = 10, ny = 8, nz = 8;
  std::string data(std::size_t(nx * ny * nz), '\0');
  for (int k = 1; k < nz - 1; ++k)
    for (int j = 1; j < ny - 1; ++j)
      for (int i = 0; i < nx; ++i) data[std::size_t(i + nx * (j + ny * k))] = 1;  // touches x = 0 and x = nx - 1
  {
    std::ofstream f(out / "box.mha", std::ios::binary);
    f << "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nOffset = 0 0 0\n"
         "TransformMatrix = 1 0 0 0 1 0 0 0 1\nElementSpacing = 5 5 5\nDimSize = "
      << nx << " " << ny << " " << nz << "\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
      << data;
  }
  auto open_count = [&](const std::string& extra) {
    const auto o = out / ("o" + std::to_string(extra.size()));
    EXPECT_EQ(test::run((test::bin_dir() / "lungmps-voxelize").string() + " --labels " + (out / "box.mha").string() +
                        " --spacing-mm 5 --out " + o.string() + extra + " 2>/dev/null"),
              0);
    const auto ps = read_particles_vtu((o / "particles.vtu").string());
    std::size_t n = 0, surf = 0;
    for (auto s : ps.surface) {
      n += s == 2;
      surf += s != 0;
    }
    EXPECT_GT(surf, 0u);
    return n;
  };
  EXPECT_EQ(open_count(""), 2u * 6 * 6);  // the two end faces, 6 x 6 particles each
  EXPECT_EQ(open_count(" --image-border closed"), 0u);
  EXPECT_EQ(test::run((test::bin_dir() / "lungmps-voxelize").string() + " --labels " + (out / "box.mha").string() +
                      " --spacing-mm 5 --image-border ajar --out " + (out / "bad").string() + " 2>/dev/null"),
            1);
  fs::remove_all(out);
}

// The superior axis is checked from the lungs' shapes: sample_ct's label map as it is (+z superior:
// the apex and the diaphragm's dome both rise towards each lung's centre) and with its slices
// reversed under the same frame (the anatomy upside down). The flipped map gets a warning naming
// the file, superior_z = -1 in the particles, and --open superior marks the low-z side open.
TEST(VoxelizeStage, SuperiorAxisFollowsTheAnatomy) {
  const auto out = test::scratch("vox-superior");
  const auto labels = seg::read_labels((test::source_dir() / "sample_ct/exhale_labels.nii.gz").string());
  auto flipped = labels;
  const auto& g = labels.grid;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) flipped.data[g.linear(i, j, k)] = labels.data[g.linear(i, j, g.size[2] - 1 - k)];
  for (std::uint8_t l : {std::uint8_t(1), std::uint8_t(2)}) {
    const auto c = seg::superior_cue(labels, l), f = seg::superior_cue(flipped, l);
    std::printf("label %d: top r %.3f bottom r %.3f; flipped %.3f %.3f\n", l, c.top_r, c.bottom_r, f.top_r, f.bottom_r);
    EXPECT_EQ(c.verdict(), 1);
    EXPECT_EQ(f.verdict(), -1);
    EXPECT_NEAR(c.top_r, -f.bottom_r, 1e-9);  // the flip makes the top the bottom
  }
  const auto fp = out / "flipped.nii.gz";
  seg::write_labels(fp.string(), flipped);
  for (bool flip : {false, true}) {
    const std::string in = flip ? fp.string() : (test::source_dir() / "sample_ct/exhale_labels.nii.gz").string();
    const auto o = out / (flip ? "f" : "u");
    ASSERT_EQ(test::run((test::bin_dir() / "lungmps-voxelize").string() + " --labels " + in +
                        " --spacing-mm 10 --open superior --open-depth-mm 20 --out " + o.string() + " 2>" + (out / "err.txt").string()),
              0)
        << test::slurp(out / "err.txt");
    const auto err = test::slurp(out / "err.txt");
    EXPECT_EQ(err.find("the z axis looks flipped") != std::string::npos, flip) << err;
    const auto ps = read_particles_vtu((o / "particles.vtu").string());
    EXPECT_EQ(ps.superior_z, flip ? -1.0 : 1.0);
    double zo = 0, za = 0;
    std::size_t no = 0;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      za += ps.z[i];
      if (ps.surface[i] == kOpenSurface) {
        zo += ps.z[i];
        ++no;
      }
    }
    ASSERT_GT(no, 0u);
    zo /= double(no);
    za /= double(ps.size());
    EXPECT_EQ(zo > za, !flip) << "open surface mean z " << zo << ", all " << za;
  }
  fs::remove_all(out);
}
