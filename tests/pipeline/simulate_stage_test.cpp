// lungmps-simulate end to end: sample_ct with the seed 001 scene, resume after an interruption,
// bad scenes, the kill-resume lock, calibration, the study stage and the installed package.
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

TEST(SimulateStage, SampleCtSeed001IsStableAndMovesTheBaseMost) {
  const auto out = test::scratch("sim-sample");
  const std::string lab = (test::source_dir() / "sample_ct/exhale_labels.nii.gz").string();
  ASSERT_EQ(test::run(bin("lungmps-voxelize") + " --labels " + lab + " --spacing-mm 5 --out " + (out / "vox").string() + " 2>/dev/null"),
            0);
  const std::string cmd = bin("lungmps-simulate") + " --particles " + (out / "vox/particles.vtu").string() + " --scene " +
                          (test::source_dir() / "pipeline/scenes/seed001_inspiration.json").string() + " --out " + (out / "sim").string() +
                          " 2>" + (out / "err.txt").string();
  ASSERT_EQ(test::run(cmd), 0) << cmd;
  const auto j = read_json(out / "sim/simulate.json");
  const auto& L = j["results"]["labels"];
  for (const char* lung : {"right_lung", "left_lung"}) {
    const double apex = L[lung]["apex_si_displacement_mm"], base = L[lung]["base_si_displacement_mm"];
    std::printf("%s: SI apex %.2f mm, base %.2f mm\n", lung, apex, base);
    EXPECT_GT(base, 3 * apex) << lung;
    EXPECT_GT(base, 10.0) << lung;
  }
  const double dv = L["tumor"]["affine_volume_change"];
  std::printf("tumor volume change %.3f %%, solver wall %.1f s, %.2f M particle-steps/s\n", 100 * dv,
              j["results"]["solver_wall_time_s"].get<double>(), j["results"]["particle_steps_per_s"].get<double>() / 1e6);
  EXPECT_LT(std::fabs(dv), 0.02);
  // The stage's peak memory: the whole process (particles, solver, outputs), above the solver's own
  // share (about 500 bytes for each of the 32 k particles) and far below a leak's.
  const double peak_mb = j.at("peak_resident_mb").get<double>();
  std::printf("peak resident %.1f MB\n", peak_mb);
  EXPECT_GT(peak_mb, 32e3 * 500 / 1048576.0);
  EXPECT_LT(peak_mb, 1000.0);
  // ParaView files: the series lists every frame, with physical times.
  EXPECT_TRUE(fs::exists(out / "sim/series.pvd"));
  EXPECT_TRUE(fs::exists(out / "sim/final.vtu"));
  const auto fin = read_points_vtu((out / "sim/final.vtu").string());
  EXPECT_TRUE(fin.arrays.count("displacement_mm"));
  EXPECT_NEAR(fin.field.at("TimeValue"), 1.3, 1e-9);
  fs::remove_all(out);
}

TEST(SimulateStage, ResumeEndsInTheSameStateAsAnUninterruptedRun) {
  const auto out = test::scratch("sim-resume");
  auto ps = test::sphere(4, 5.0);
  write_particles_vtu((out / "p.vtu").string(), ps);
  json scene = {{"schema_version", 1},
                {"integrator", {{"type", "semi_implicit"}}},
                {"time", {{"end_s", 0.2}}},
                {"materials", {{"lung", test::material(780, 0.46, 960, 0.013)}}},
                {"loads", json::array({{{"type", "surface_radial"}, {"traction_pa", 5}, {"profile", "smoothstep"}, {"ramp_s", 0.2}}})},
                {"output", {{"frame_interval_s", 0.05}}}};
  std::ofstream(out / "s.json") << scene.dump();
  const std::string common = bin("lungmps-simulate") + " --particles " + (out / "p.vtu").string() + " --scene " + (out / "s.json").string();
  ASSERT_EQ(test::run(common + " --out " + (out / "a").string() + " 2>/dev/null"), 0);
  ASSERT_EQ(test::run(common + " --out " + (out / "b").string() + " --max-steps 37 2>/dev/null"), 0);
  EXPECT_FALSE(fs::exists(out / "b/final.vtu"));
  EXPECT_EQ(read_json(out / "b/simulate.json")["results"]["status"], "incomplete");
  ASSERT_EQ(test::run(common + " --out " + (out / "b").string() + " --resume 2>/dev/null"), 0);
  const auto a = read_points_vtu((out / "a/final.vtu").string()), b = read_points_vtu((out / "b/final.vtu").string());
  ASSERT_EQ(a.x.size(), b.x.size());
  for (std::size_t i = 0; i < a.x.size(); ++i) {
    EXPECT_EQ(a.x[i], b.x[i]);
    EXPECT_EQ(a.z[i], b.z[i]);
  }
  // The same series of frames, and markers/energy files of the same length.
  EXPECT_EQ(read_json(out / "a/simulate.json")["results"]["frames"], read_json(out / "b/simulate.json")["results"]["frames"]);
  fs::remove_all(out);
}

TEST(SimulateStage, BadScenesFailWithTheKeyAndNoOutput) {
  const auto out = test::scratch("sim-bad");
  write_particles_vtu((out / "p.vtu").string(), test::block(3, 3, 3, 5.0));
  auto try_scene = [&](const json& s) {
    std::ofstream(out / "s.json") << s.dump();
    return test::run(bin("lungmps-simulate") + " --particles " + (out / "p.vtu").string() + " --scene " + (out / "s.json").string() +
                     " --out " + (out / "o").string() + " 2>" + (out / "err.txt").string());
  };
  json s = {{"schema_version", 1}, {"time", {{"end_s", 0.1}}}, {"materials", {{"lung", test::material(780, 0.5, 960)}}}};
  EXPECT_EQ(try_scene(s), 1);
  {
    std::ifstream e(out / "err.txt");
    std::string all((std::istreambuf_iterator<char>(e)), {});
    EXPECT_NE(all.find("poisson_ratio"), std::string::npos) << all;
  }
  s["materials"]["lung"]["poisson_ratio"] = 0.3;
  s["integrator"] = {{"type", "euler"}};
  EXPECT_EQ(try_scene(s), 1);
  EXPECT_FALSE(fs::exists(out / "o/final.vtu"));
  EXPECT_FALSE(fs::exists(out / "o/simulate.json"));
  EXPECT_EQ(test::run(bin("lungmps-simulate") + " --particles /nonexistent.vtu --scene " + (out / "s.json").string() + " --out " +
                      (out / "o").string() + " 2>/dev/null"),
            2);
  fs::remove_all(out);
}
// A run killed with SIGKILL mid-way leaves its lock: a second run refuses without --force; the
// resumed run ends bit for bit where an uninterrupted run ends. Same thread count: identical
// outputs; another thread count: the same within round-off.
TEST(SimulateStage, KillResumeLockAndDeterminism) {
  const auto out = test::scratch("sim-kill");
  write_particles_vtu((out / "p.vtu").string(), test::sphere(7, 5.0));
  json scene = {{"schema_version", 1},
                {"integrator", {{"type", "semi_implicit"}}},
                {"time", {{"end_s", 0.6}}},
                {"materials", {{"lung", test::material(780, 0.46, 960, 0.013)}}},
                {"loads", json::array({{{"type", "surface_radial"}, {"traction_pa", 5}, {"profile", "smoothstep"}, {"ramp_s", 0.6}}})},
                {"output", {{"frame_interval_s", 0.05}, {"checkpoint_every_steps", 20}}}};
  std::ofstream(out / "s.json") << scene.dump();
  const std::string common = bin("lungmps-simulate") + " --particles " + (out / "p.vtu").string() + " --scene " + (out / "s.json").string();
  ASSERT_EQ(test::run(common + " --threads 2 --out " + (out / "a").string() + " 2>/dev/null"), 0);
  ASSERT_EQ(test::run(common + " --threads 2 --out " + (out / "a2").string() + " 2>/dev/null"), 0);
  ASSERT_EQ(test::run(common + " --threads 1 --out " + (out / "one").string() + " 2>/dev/null"), 0);
  // A run stopped part-way (--max-steps: a checkpoint, no final state) with the lock a killed run
  // leaves behind: --resume refuses the stale lock (exit 1), --resume --force continues it.
  const std::string b = (out / "b").string();
  ASSERT_EQ(test::run(common + " --threads 2 --max-steps 45 --out " + b + " 2>/dev/null"), 0);
  ASSERT_TRUE(fs::exists(out / "b/checkpoint.bin"));
  EXPECT_FALSE(fs::exists(out / "b/final.vtu"));
  std::ofstream(out / "b/.simulate.lock") << "999999\n";
  EXPECT_EQ(test::run(common + " --threads 2 --out " + b + " --resume 2>/dev/null"), 1);
  ASSERT_EQ(test::run(common + " --threads 2 --out " + b + " --resume --force 2>/dev/null"), 0);
  // And a run killed (SIGKILL) once it has written a checkpoint resumes to the same bits too.
  const std::string c = (out / "c").string();
  ASSERT_EQ(test::run("(" + common + " --threads 2 --out " + c + " 2>/dev/null & echo $! > " + c + ".pid; wait) >/dev/null 2>&1 &"), 0);
  for (int k = 0; k < 600 && !fs::exists(out / "c/checkpoint.bin"); ++k) test::run("sleep 0.05");
  test::run("kill -9 $(cat " + c + ".pid) 2>/dev/null; sleep 0.3");
  ASSERT_TRUE(fs::exists(out / "c/checkpoint.bin"));
  const bool finished = fs::exists(out / "c/simulate.json");
  if (!finished) { ASSERT_EQ(test::run(common + " --threads 2 --out " + c + " --resume --force 2>/dev/null"), 0); }
  const auto A = read_points_vtu((out / "a/final.vtu").string()), A2 = read_points_vtu((out / "a2/final.vtu").string());
  const auto B = read_points_vtu((out / "b/final.vtu").string()), O = read_points_vtu((out / "one/final.vtu").string());
  const auto C = read_points_vtu((out / "c/final.vtu").string());
  double worst = 0;
  for (std::size_t i = 0; i < A.x.size(); ++i) {
    EXPECT_EQ(A.x[i], A2.x[i]);
    EXPECT_EQ(A.x[i], B.x[i]);
    EXPECT_EQ(A.z[i], B.z[i]);
    EXPECT_EQ(A.x[i], C.x[i]);
    worst = std::max(worst, std::fabs(A.arrays.at("displacement_mm")[3 * i] - O.arrays.at("displacement_mm")[3 * i]));
  }
  std::printf("stopped at 45 steps and resumed: same bits; kill/resume: %s; 1 vs 2 threads: max displacement difference %.2e mm\n",
              finished ? "finished before the kill" : "resumed", worst);
  EXPECT_LT(worst, 1e-6);
  fs::remove_all(out);
}

// lungmps-study: error against run time; the error falls with resolution.
TEST(StudyStage, ErrorFallsWithResolution) {
  const auto out = test::scratch("study");
  ASSERT_EQ(test::run(bin("lungmps-study") + " --resolutions 8,16 --integrators semi_implicit --out " + out.string() + " 2>/dev/null"), 0);
  const auto j = read_json(out / "study.json");
  const auto& runs = j["results"]["runs"];
  ASSERT_EQ(runs.size(), 2u);
  std::printf("study: error %.4f at 8, %.4f at 16 particles along L\n", runs[0]["error"].get<double>(), runs[1]["error"].get<double>());
  EXPECT_LT(runs[1]["error"].get<double>(), runs[0]["error"].get<double>());
  EXPECT_LT(runs[1]["error"].get<double>(), 0.15);
  EXPECT_TRUE(fs::exists(out / "study.csv"));
  EXPECT_TRUE(fs::exists(out / "study.svg"));
  fs::remove_all(out);
}

// The lung-shape traction case against CalculiX: the Learn2Reg expiration mask split into its
// lungs, particles at 7 mm, a uniform outward traction of 1 Pa, each lung's top 5 % of its height
// held; the references are CalculiX on the same cells (docs/calculix/lung_traction.py, committed in
// tests/validation/reference/lung_traction_7mm_{inner_,}calculix.txt), one per clamp: `inner` holds
// only the nodes no free cell touches (what held particles are), `cells` every node of the held
// cells, half a cell beyond the held particles (what the mirror clamp at the band's faces is).
// Asserted, with a margin over what this machine measured (docs/study.md), for
// mps_song, the lung default: each particle clamp against its own FE clamp (2.4 % and 3.0 %, the rigid
// rotation in the error at most a third of the lung's own), and held particles against the other
// clamp (8.1 %, the rotation that was taken for a spurious one), and the load: its own consistent
// load, 0.80 of T V (as measured; tl_corrected's is T V: SurfaceRadial.TheNormalLoadsVirial...).
TEST(StudyStage, LungShapeTractionAgainstCalculix) {
  LUNGMPS_REQUIRE_SHARED("learn2reg-lungct-012/case_012_exp.nii.gz");
  const auto out = test::scratch("fe-lung");
  const auto ref = [](const std::string& clamp) {
    return (test::source_dir() / ("tests/validation/reference/lung_traction_7mm_" + clamp + "calculix.txt")).string();
  };
  ASSERT_EQ(test::run(bin("lungmps-segment") + " --labels " + (test::shared_data() / "learn2reg-lungct-012/case_012_exp.nii.gz").string() +
                      " --out " + (out / "seg").string() + " 2>/dev/null"),
            0);
  ASSERT_EQ(test::run(bin("lungmps-voxelize") + " --labels " + (out / "seg/labels.nii.gz").string() +
                      " --spacing-mm 7 --image-border closed --out " + (out / "vox").string() + " 2>/dev/null"),
            0);
  auto study = [&](const std::string& reference, const std::string& extra, const std::string& dir) {
    EXPECT_EQ(test::run(bin("lungmps-study") + " --case fe_lung --particles " + (out / "vox/particles.vtu").string() + " --reference " +
                        reference + " --formulations mps_song" + extra + " --out " + (out / dir).string() + " 2>/dev/null"),
              0);
    const auto j = read_json(out / dir / "study.json")["results"];
    EXPECT_EQ(j["reference_clamp"].get<std::string>(), reference == ref("inner_") ? "inner" : "cells");
    return j["runs"].at(0);
  };
  const auto fixed = study(ref("inner_"), "", "fixed"), mirror = study(ref(""), " --mirror-clamp", "mirror"),
             unmatched = study(ref(""), "", "unmatched");
  // The largest over the two lungs of the rigid rotation in the error, as a fraction of the FE's own.
  auto rot = [](const nlohmann::json& r) {
    double worst = 0;
    for (const char* l : {"1", "2"})
      worst = std::max(worst, r["label_rotation_mrad"][l].get<double>() / r["label_fe_rotation_mrad"][l].get<double>());
    return worst;
  };
  for (const auto* r : {&fixed, &mirror, &unmatched})
    std::printf(
        "fe_lung mps_song, %s: %zu particles, L2 error %.4f, rotation in the error %.2f of the FE's, work %.4f of the FE's, virial %.4f "
        "of T V, %.1f s\n",
        r == &fixed    ? "held particles / FE inner clamp"
        : r == &mirror ? "mirror clamp / FE cells clamp"
                       : "held particles / FE cells clamp",
        (*r)["particles"].get<std::size_t>(), (*r)["rms_error"].get<double>(), rot(*r),
        (*r)["external_work_j"].get<double>() / (*r)["fe_external_work_j"].get<double>(),
        (*r)["load_virial_j"].get<double>() / (*r)["traction_times_volume_j"].get<double>(), (*r)["wall_s"].get<double>());
  EXPECT_EQ(fixed["dropped_particles"].get<std::size_t>(), 12u);  // as the reference's mesh (dropped_cells)
  EXPECT_NEAR(fixed["load_virial_j"].get<double>() / fixed["traction_times_volume_j"].get<double>(), 0.80, 0.02);
  EXPECT_LT(fixed["rms_error"].get<double>(), 0.035);
  EXPECT_LT(mirror["rms_error"].get<double>(), 0.04);
  EXPECT_LT(rot(fixed), 0.45);
  EXPECT_LT(rot(mirror), 0.4);
  EXPECT_GT(unmatched["rms_error"].get<double>(), 2 * fixed["rms_error"].get<double>());
  // What leans the lungs that is left: the consistent load crosses the thin band's boundary, and the
  // free parts carry 0.82 of the FE's net load on them (docs/study.md).
  EXPECT_NEAR(fixed["free_load_ratio"].get<double>(), 0.82, 0.04);
  fs::remove_all(out);
}

// A surface load whose nodal forces do not balance, with nothing holding the body, is named in a
// warning (the lung would move as a whole); a balanced one (uniform outward traction on closed
// lungs) and the same unbalanced one with a constraint are not.
TEST(SimulateStage, WarnsOfAnUnbalancedLoadOnAFreeBody) {
  const auto out = test::scratch("unbalanced");
  const auto particles = sample_ct_10mm();
  auto warns = [&](const std::string& loads, const std::string& constraints) {
    const auto scene = out / "scene.json";
    std::ofstream(scene) << R"({"schema_version": 1, "time": {"end_s": 0.2}, "materials": {"lung": {"labels": [1, 2, 4], )"
                         << R"("youngs_modulus_pa": 780, "poisson_ratio": 0.3, "density_kg_m3": 960}}, "loads": [)" << loads
                         << "], \"constraints\": [" << constraints << "]}";
    const std::string cmd = bin("lungmps-simulate") + " --particles " + particles.string() + " --scene " + scene.string() +
                            " --max-steps 2 --force --out " + (out / "s").string() + " 2>" + (out / "err.txt").string();
    EXPECT_EQ(test::run(cmd), 0) << test::slurp(out / "err.txt");
    return test::slurp(out / "err.txt").find("is unbalanced") != std::string::npos;
  };
  EXPECT_TRUE(warns(R"({"type": "bottom_pressure", "pressure_pa": 20, "labels": [1, 2]})", ""));
  EXPECT_FALSE(warns(R"({"type": "surface_radial", "traction_pa": 20, "labels": [1, 2]})", ""));
  EXPECT_FALSE(
      warns(R"({"type": "bottom_pressure", "pressure_pa": 20, "labels": [1, 2]})", R"({"type": "fixed", "labels": [1, 2], "top_mm": 10})"));
  fs::remove_all(out);
}

// --calibrate-to with the relax integrator: relax does not advance time, so a trial run that does
// not converge stops at integrator.max_steps with one line naming it (it looped forever before).
TEST(SimulateStage, CalibrateWithRelaxStopsAtItsStepLimit) {
  const auto out = test::scratch("relaxcal");
  std::ifstream in(test::source_dir() / "pipeline/scenes/seed001_inspiration.json");
  std::string scene((std::istreambuf_iterator<char>(in)), {});
  const auto a = scene.find("\"integrator\""), b = scene.find('}', a);
  ASSERT_NE(a, std::string::npos);
  scene.replace(a, b - a + 1, R"("integrator": {"type": "relax", "tolerance": 1e-12, "max_steps": 30})");
  std::ofstream(out / "relax.json") << scene;
  const int rc =
      test::run(bin("lungmps-simulate") + " --particles " + sample_ct_10mm().string() + " --scene " + (out / "relax.json").string() +
                " --calibrate-to " + (test::source_dir() / "sample_ct/inhale_labels.nii.gz").string() + " --out " + (out / "s").string() +
                " 2>" + (out / "err.txt").string());
  EXPECT_EQ(rc, 3);
  EXPECT_NE(test::slurp(out / "err.txt").find("did not converge in 30 steps"), std::string::npos) << test::slurp(out / "err.txt");
  EXPECT_FALSE(fs::exists(out / "s/simulate.json"));
  fs::remove_all(out);
}

// The seed-style drive calibrated to the end state: the secant on the load scale until the lungs'
// mean SI extent gain matches the end labels' (within 0.25 mm), on sample_ct at 10 mm.
TEST(SimulateStage, CalibrateToMatchesTheEndStateSiGain) {
  const auto out = test::scratch("sim-calibrate");
  const auto s = test::source_dir() / "sample_ct";
  const std::string cmd = bin("lungmps-simulate") + " --particles " + sample_ct_10mm().string() + " --scene " +
                          (test::source_dir() / "pipeline/scenes/seed001_inspiration.json").string() + " --calibrate-to " +
                          (s / "inhale_labels.nii.gz").string() + " --out " + (out / "sim").string() + " 2>" + (out / "err.txt").string();
  ASSERT_EQ(test::run(cmd), 0) << cmd;
  const auto j = read_json(out / "sim/simulate.json");
  const auto& c = j["results"]["calibration"];
  const double target = c["target_si_gain_mm"], got = c["final_si_gain_mm"], scale = c["load_scale"];
  std::printf("calibration: target SI gain %.2f mm, reached %.2f mm at load scale %.3f after %zu runs\n", target, got, scale,
              c["iterations"].size());
  EXPECT_GT(target, 5.0);  // sample_ct's lungs lengthen by about 20 mm
  EXPECT_LT(std::fabs(got - target), 0.25);
  EXPECT_GT(scale, 0.01);
  EXPECT_LT(scale, 100.0);
  EXPECT_GE(c["iterations"].size(), 2u);
  fs::remove_all(out);
}

// cmake --install into a scratch prefix, then a program outside the tree built with
// find_package(lungmps) and lungmps::solver: a free block under gravity falls as symplectic Euler
// says (z_n = g dt^2 n (n + 1) / 2 after n steps of dt = t / n: the elastic forces of a rigid
// translation vanish), and the installed scenes read back; the stage binaries are installed too.
TEST(Install, PackageConfigBuildsAProgramOnTheSolver) {
  const auto out = test::scratch("install");
  const auto build = test::bin_dir().parent_path();
  auto run = [&](const std::string& c) { return test::run(c + " >>" + (out / "log.txt").string() + " 2>&1"); };
  ASSERT_EQ(run("cmake --install " + build.string() + " --prefix " + (out / "prefix").string()), 0) << test::slurp(out / "log.txt");
  for (const char* b : {"lungmps-phases", "lungmps-segment", "lungmps-voxelize", "lungmps-simulate", "lungmps-compare"})
    EXPECT_TRUE(fs::exists(out / "prefix/bin" / b)) << b;
  EXPECT_TRUE(fs::exists(out / "prefix/share/lungmps/scenes/surface_driven.json"));
  // Each stage's manual page is installed, renders without a troff warning, and names every option
  // its --help lists (both come from the one option table).
  for (const char* b : {"lungmps-phantom", "lungmps-phases", "lungmps-segment", "lungmps-register", "lungmps-voxelize", "lungmps-simulate",
                        "lungmps-compare", "lungmps-study"}) {
    const auto page = out / "prefix/share/man/man1" / (std::string(b) + ".1");
    ASSERT_TRUE(fs::exists(page)) << page;
    const auto txt = out / (std::string(b) + ".txt"), err = out / (std::string(b) + ".err");
    ASSERT_EQ(test::run("groff -man -Tascii -P-bou -ww " + page.string() + " > " + txt.string() + " 2> " + err.string()), 0) << b;
    EXPECT_EQ(test::slurp(err), "") << b << ": troff warnings";
    const std::string man = test::slurp(txt);
    EXPECT_NE(man.find("NAME"), std::string::npos) << b;
    EXPECT_NE(man.find("EXIT STATUS"), std::string::npos) << b;
    ASSERT_EQ(test::run((out / "prefix/bin" / b).string() + " --help > " + (out / "help.txt").string()), 0) << b;
    std::istringstream help(test::slurp(out / "help.txt"));
    int options = 0;
    for (std::string line; std::getline(help, line);) {
      if (line.rfind("  --", 0) != 0) continue;
      const std::string opt = line.substr(2, line.find(' ', 2) - 2);
      EXPECT_NE(man.find(opt), std::string::npos) << b << ": " << opt << " is in --help, not in the manual page";
      ++options;
    }
    EXPECT_GT(options, 7) << b;
  }
  ASSERT_EQ(run("cmake -S " + (test::source_dir() / "tests/pipeline/consumer").string() + " -B " + (out / "consumer").string() +
                " -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=" + (out / "prefix").string()),
            0)
      << test::slurp(out / "log.txt");
  ASSERT_EQ(run("cmake --build " + (out / "consumer").string()), 0) << test::slurp(out / "log.txt");
  ASSERT_EQ(test::run((out / "consumer/consumer").string() + " > " + (out / "result.txt").string()), 0);
  std::istringstream in(test::slurp(out / "result.txt"));
  std::size_t n = 0;
  long steps = 0;
  double t = 0, umax = 0;
  std::string integrator;
  in >> n >> steps >> t >> umax >> integrator;
  std::printf("installed solver: %zu particles, %ld steps to t %.4e s, fall %.6f mm; the shipped scene's integrator %s\n", n, steps, t,
              umax, integrator.c_str());
  EXPECT_EQ(n, 64u);
  EXPECT_EQ(steps, 20);
  const double dt = t / double(steps);
  EXPECT_NEAR(umax, 1e3 * 9.81 * dt * dt * double(steps * (steps + 1)) / 2, 1e-6 * (1 + umax));
  EXPECT_EQ(integrator, "semi_implicit");
  fs::remove_all(out);
}
