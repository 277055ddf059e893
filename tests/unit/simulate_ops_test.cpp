// What lungmps-simulate computes around the solver, as library code: the target fields
// (pipeline/target_fields), the load calibration (pipeline/calibration) and the run driver
// (pipeline/run_driver), against answers that are known.
#include <gtest/gtest.h>

#include <cmath>

#include "particles/error.hpp"
#include "particles/voxelize.hpp"
#include "pipeline/simulate/calibration.hpp"
#include "pipeline/simulate/run_driver.hpp"
#include "pipeline/simulate/target_fields.hpp"
#include "solver/checkpoint.hpp"

using namespace lungmps;
using nlohmann::json;

namespace {

// A label map on a 1 mm grid over [-20, 60) mm^3 with label 1 in the box [lo, hi) mm.
LabelVolume box_map(const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
  ImageGrid g;
  g.size = {80, 80, 80};
  g.spacing = {1, 1, 1};
  g.origin = {-19.5, -19.5, -19.5};
  LabelVolume v(g);
  for (std::size_t k = 0; k < 80; ++k)
    for (std::size_t j = 0; j < 80; ++j)
      for (std::size_t i = 0; i < 80; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        bool in = true;
        for (int a = 0; a < 3; ++a) in = in && p[std::size_t(a)] >= lo[std::size_t(a)] && p[std::size_t(a)] < hi[std::size_t(a)];
        v.at(i, j, k) = in ? 1 : 0;
      }
  return v;
}

json scene_json() {
  return {{"schema_version", 1},
          {"time", {{"end_s", 0.2}}},
          {"materials",
           {{"lung",
             {{"labels", {1}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.3}, {"density_kg_m3", 960}, {"viscosity_m2_s", 0.013}}}}},
          {"loads", json::array({{{"type", "surface_radial"}, {"traction_pa", 20}, {"profile", "linear"}, {"ramp_s", 0.2}}})},
          {"output", {{"frame_interval_s", 0.05}, {"marker_interval_s", 0.01}}}};
}

}  // namespace

// A 30 mm block of particles (cells [0, 30) mm) whose end map reaches 4 mm further along +x: at a
// +x face particle (x = 27.5 mm) the end field reads -6.5 mm and the start field (from the
// particles' own cells) -2.5 mm, the end surface 4 mm outside the start one; at a -x face particle
// both read -2.5 mm. A start map without the label, or no pulled label, is refused naming the file.
TEST(TargetFields, ABlockAndItsLongerEndMap) {
  const auto ps = lattice_block(6, 6, 6, 5.0);
  TargetMaps maps;
  maps.end = box_map({0, 0, 0}, {34, 30, 30});
  maps.end_file = "end.nii.gz";
  std::vector<bool> pulled(256, false);
  pulled[1] = true;
  std::vector<std::string> said;
  const auto t = build_target_surfaces(ps, pulled, maps, [&](const std::string& m) { said.push_back(m); });
  ASSERT_EQ(t.labels, std::vector<std::uint8_t>{1});
  ASSERT_EQ(t.sdf_mm.size(), 1u);
  ASSERT_EQ(t.start_sdf_mm.size(), 1u);
  const Vec3d plus{27.5, 17.5, 17.5}, minus{2.5, 17.5, 17.5};
  EXPECT_NEAR(sample_trilinear(t.sdf_mm[0], plus), -6.5, 0.6);
  EXPECT_NEAR(sample_trilinear(t.start_sdf_mm[0], plus), -2.5, 0.6);
  EXPECT_NEAR(sample_trilinear(t.sdf_mm[0], minus), -2.5, 0.6);
  EXPECT_NEAR(sample_trilinear(t.start_sdf_mm[0], minus), -2.5, 0.6);
  EXPECT_FALSE(said.empty());
  // Far outside the label's own box the fields read "far".
  EXPECT_GT(sample_trilinear(t.sdf_mm[0], Vec3d{-19, -19, -19}), 15.0);

  auto bad = maps;
  bad.start = box_map({0, 0, 0}, {0, 0, 0});  // empty
  bad.start_file = "start.nii.gz";
  try {
    build_target_surfaces(ps, pulled, bad, [](const std::string&) {});
    ADD_FAILURE();
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("start.nii.gz"), std::string::npos) << e.what(); }
  try {
    build_target_surfaces(ps, std::vector<bool>(256, false), maps, [](const std::string&) {});
    ADD_FAILURE();
  } catch (const InputError& e) { EXPECT_NE(std::string(e.what()).find("end.nii.gz"), std::string::npos) << e.what(); }
}

// The calibration finds the load scale whose SI gain matches the end map's: a block stretched
// along z by a uniaxial traction (tl_corrected, linear, relaxed to equilibrium) grows linearly with
// the load, so the secant lands within its 0.25 mm tolerance of the 2 mm asked.
TEST(Calibration, TheSecantFindsTheScaleOfALinearStretch) {
  const auto ps = lattice_block(4, 4, 8, 5.0);
  auto j = scene_json();
  j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", "linear"}};
  j["integrator"] = {{"type", "relax"}, {"tolerance", 1e-8}};
  j["materials"]["lung"]["viscosity_m2_s"] = 0;
  j["loads"] = json::array({{{"type", "surface_traction"}, {"traction_pa", 5}, {"direction", {0, 0, 1}}, {"profile", "constant"}}});
  j["constraints"] = json::array({{{"type", "fixed"}, {"components", "xyz"}, {"bottom_mm", 1}}});
  const auto scene = solver::read_scene(j, "scene", ".");
  const auto end = box_map({0, 0, 0}, {20, 20, 42});  // the block's 40 mm + 2 mm
  auto make = [&] { return std::make_unique<solver::Simulation>(ps, scene); };
  const auto c = calibrate_load_scale(make, ps, "p.vtu", end, "end.nii.gz", scene, [](const std::string&) {});
  const double got = c.record["final_si_gain_mm"];
  std::printf("calibration: scale %.4f, SI gain %.4f mm (asked %.4f), %zu trials\n", c.load_scale, got,
              double(c.record["target_si_gain_mm"]), c.record["iterations"].size());
  EXPECT_NEAR(double(c.record["target_si_gain_mm"]), 2.0, 1e-9);
  EXPECT_NEAR(got, 2.0, 0.25);
  EXPECT_LE(c.record["iterations"].size(), 4u);  // linear: the first secant step lands
  EXPECT_THROW(calibrate_load_scale(make, lattice_block(4, 4, 8, 5.0, 4), "t.vtu", end, "end.nii.gz", scene, [](const std::string&) {}),
               InputError);
}

// The run driver: frames at every frame interval (t = 0, 0.05, ..., 0.2: five, in series.pvd), a
// sample of every label at every marker interval, and a run stopped at --max-steps and resumed from
// its checkpoint (the simulation's bytes and the record) ends in the same state and writes the
// same rows as one run straight through.
TEST(RunDriver, FramesSamplesAndAResumedRunAreTheSame) {
  const auto ps = lattice_block(6, 6, 6, 5.0);
  const auto scene = solver::read_scene(scene_json(), "scene", ".");
  auto hooks_for = [](std::vector<std::string>& frames, std::string& pvd_text, std::function<void()> ck) {
    RunHooks h;
    h.write_frame = [&frames](const std::string& f) { frames.push_back(f); };
    h.write_series = [&pvd_text](const std::string& t) { pvd_text = t; };
    h.checkpoint = std::move(ck);
    h.progress = [](double, const std::string&) {};
    h.warn = h.debug = [](const std::string&) {};
    return h;
  };
  // Straight through.
  solver::Simulation a(ps, scene);
  RunRecord ra;
  std::vector<std::string> fa;
  std::string pa;
  RunDriver da(a, ps, ra, hooks_for(fa, pa, [] {}));
  ASSERT_TRUE(da.run());
  EXPECT_EQ(fa.size(), 5u);
  EXPECT_EQ(fa.back(), "frames/frame_000004.vtu");
  EXPECT_NE(pa.find("frames/frame_000004.vtu"), std::string::npos);
  EXPECT_EQ(ra.label_rows.size(), 21u);  // t = 0, 0.01, ..., 0.2
  // Stopped after 7 steps, then resumed from what the checkpoint kept.
  std::vector<char> bytes;
  std::string record;
  solver::Simulation b(ps, scene);
  RunRecord rb;
  std::vector<std::string> fb;
  std::string pb;
  RunDriver db(b, ps, rb, hooks_for(fb, pb, [&] {
                 bytes = b.save();
                 record = rb.to_json().dump();
               }));
  ASSERT_FALSE(db.run(7));
  solver::Simulation c(ps, scene);
  c.load(bytes);
  RunRecord rc;
  rc.from_json(json::parse(record));
  RunDriver dc(c, ps, rc, hooks_for(fb, pb, [] {}));
  ASSERT_TRUE(dc.run());
  EXPECT_EQ(fb, fa);
  EXPECT_EQ(dc.trajectories_csv(), da.trajectories_csv());
  EXPECT_EQ(dc.energy_csv(), da.energy_csv());
  EXPECT_EQ(c.state().x, a.state().x);
  EXPECT_EQ(c.state().vz, a.state().vz);
}
