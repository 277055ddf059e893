#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "particles/error.hpp"
#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "test_env.hpp"

using namespace lungmps;

namespace {
ParticleSet small_set() {
  ImageGrid g;
  g.size = {6, 5, 4};
  g.spacing = {1.5, 1.5, 2.0};
  g.origin = {-10, 20, -300};
  LabelVolume v(g);
  for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = std::uint8_t(1 + (i % 3 == 0));
  VoxelizeOptions opt;
  opt.spacing_mm = 2;
  opt.keep = {1, 2};
  auto ps = voxelize(v, opt, nullptr);
  attach_markers(ps, g, {{"S6", {-8, 22, -298}}, {"S3", {-7, 23, -297}}});
  return ps;
}
}  // namespace

TEST(VtuIo, ParticlesRoundTripExactlyThroughOurReader) {
  const auto dir = test::scratch("vtu");
  const auto ps = small_set();
  write_particles_vtu((dir / "p.vtu").string(), ps);
  const auto back = read_particles_vtu((dir / "p.vtu").string());
  ASSERT_EQ(back.size(), ps.size());
  EXPECT_EQ(back.x, ps.x);
  EXPECT_EQ(back.y, ps.y);
  EXPECT_EQ(back.z, ps.z);
  EXPECT_EQ(back.id, ps.id);
  EXPECT_EQ(back.label, ps.label);
  EXPECT_EQ(back.volume_mm3, ps.volume_mm3);
  EXPECT_EQ(back.surface, ps.surface);
  EXPECT_EQ(back.nx, ps.nx);
  EXPECT_EQ(back.depth_mm, ps.depth_mm);
  EXPECT_DOUBLE_EQ(back.spacing_mm, ps.spacing_mm);
  ASSERT_EQ(back.markers.size(), 2u);
  EXPECT_EQ(back.markers[1].name, "S3");
  EXPECT_EQ(back.markers[1].particles, ps.markers[1].particles);
  EXPECT_EQ(back.markers[1].weights, ps.markers[1].weights);
  std::filesystem::remove_all(dir);
}

TEST(VtuIo, VtkReaderSeesNamedArraysAndVertexCells) {
  const auto dir = test::scratch("vtu2");
  const auto ps = small_set();
  write_particles_vtu((dir / "p.vtu").string(), ps);
  // read_points_vtu goes through vtkXMLUnstructuredGridReader and returns every array as doubles.
  const auto d = read_points_vtu((dir / "p.vtu").string());
  ASSERT_EQ(d.x.size(), ps.size());
  for (const char* name : {"id", "label", "volume_mm3", "surface", "normal", "depth_mm"}) EXPECT_TRUE(d.arrays.count(name)) << name;
  EXPECT_EQ(d.components.at("normal"), 3);
  EXPECT_DOUBLE_EQ(d.field.at("spacing_mm"), 2.0);
  for (std::size_t i = 0; i < ps.size(); ++i) EXPECT_DOUBLE_EQ(d.arrays.at("label")[i], ps.label[i]);
  std::filesystem::remove_all(dir);
}

TEST(VtuIo, MissingArraysTruncatedAndNanFilesAreRejected) {
  const auto dir = test::scratch("vtu3");
  const auto ps = small_set();
  // A file with points but no particle arrays.
  write_points_vtu((dir / "bare.vtu").string(), ps.x, ps.y, ps.z, {});
  try {
    read_particles_vtu((dir / "bare.vtu").string());
    FAIL();
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("'id' is missing"), std::string::npos) << e.what(); }
  // Truncated file.
  write_particles_vtu((dir / "p.vtu").string(), ps);
  const auto sz = std::filesystem::file_size(dir / "p.vtu");
  std::filesystem::resize_file(dir / "p.vtu", sz / 2);
  EXPECT_THROW(read_particles_vtu((dir / "p.vtu").string()), InputError);
  // NaN position.
  auto bad = ps;
  bad.x[1] = std::nan("");
  write_particles_vtu((dir / "nan.vtu").string(), bad);
  EXPECT_THROW(read_particles_vtu((dir / "nan.vtu").string()), InputError);
  std::filesystem::remove_all(dir);
}
