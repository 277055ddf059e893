#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include "particles/error.hpp"
#include "particles/neighbours.hpp"
#include "particles/units.hpp"
#include "solver/mps_song.hpp"
#include "solver/pair_loop.hpp"
#include "solver/registry.hpp"
#include "solver/scene.hpp"
#include "solver/simulation.hpp"
#include "solver/stability.hpp"
#include "solver_fixtures.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

namespace {
json base() { return {{"schema_version", 1}, {"time", {{"end_s", 0.01}}}, {"materials", {{"lung", test::material(780, 0.46, 960)}}}}; }
std::string usage_error(const json& j) {
  try {
    read_scene(j, "scene.json", ".");
  } catch (const UsageError& e) { return e.what(); }
  return "";
}
}  // namespace

TEST(Scene, ShippedScenesParse) {
  for (const char* f : {"seed001_inspiration.json", "seed000_radial.json"}) {
    const auto sc = read_scene_file(std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/pipeline/scenes/" + f);
    EXPECT_EQ(sc.schema_version, 1) << f;
    EXPECT_FALSE(sc.loads.empty()) << f;
  }
}

// The surface-driven scenes: the default pulls without a support cap, with strain relief 0.8, and
// blends the fields; the capped one has support_exponent 2 and no relief. The new keys are
// range-checked and named.
TEST(Scene, SurfaceDrivenScenesParse) {
  const std::string dir = std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/pipeline/scenes/";
  const auto plain = read_scene_file(dir + "surface_driven.json"), capped = read_scene_file(dir + "surface_driven_capped.json");
  ASSERT_EQ(plain.loads_of<TargetSurfaceSpec>().size(), 1u);
  ASSERT_EQ(capped.loads_of<TargetSurfaceSpec>().size(), 1u);
  const auto& p = *plain.loads_of<TargetSurfaceSpec>()[0];
  const auto& c = *capped.loads_of<TargetSurfaceSpec>()[0];
  EXPECT_EQ(p.support_exponent, 0.0);
  EXPECT_EQ(c.support_exponent, 2.0);
  EXPECT_EQ(p.morph, "blend");
  EXPECT_EQ(p.relief_ratio, 0.8);
  // The pleura pulled at 3000 Pa/mm, a tumor's interface at 1000 (its volume kept; docs/study.md).
  EXPECT_EQ(p.stiffness_pa_per_mm, 3000.0);
  EXPECT_EQ(p.interface_stiffness_pa_per_mm, 1000.0);
  EXPECT_EQ(c.relief_ratio, 0.0);
  EXPECT_EQ(c.max_pull_mm, p.max_pull_mm);
  // The default holds its pairs above half their length and damps the spins (Learn2Reg at 2 mm).
  EXPECT_TRUE(plain.spin_viscosity);
  EXPECT_FALSE(capped.spin_viscosity);
  ASSERT_EQ(plain.constraints.size(), 1u);
  EXPECT_EQ(plain.constraints[0]->compression_floor(), 0.5);
  auto load = [](const nlohmann::json& extra) {
    nlohmann::json l = {{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"max_pull_mm", 0.3}};
    l.update(extra);
    return nlohmann::json{
        {"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}, {"loads", {l}}};
  };
  auto error_of = [](const nlohmann::json& j) {
    try {
      test::scene(j);
    } catch (const std::exception& e) { return std::string(e.what()); }
    return std::string();
  };
  EXPECT_NE(error_of(load({{"morph", "sideways"}})).find("morph"), std::string::npos);
  EXPECT_NE(error_of(load({{"support_exponent", 5}})).find("support_exponent"), std::string::npos);
  EXPECT_EQ(error_of(load({{"morph", "displacement"}, {"support_exponent", 2}})), "");
  EXPECT_NE(error_of(load({{"relief_ratio", 1.0}})).find("relief_ratio"), std::string::npos);  // [0, 1)
  EXPECT_NE(error_of(load({{"relief_ratio", -0.1}})).find("relief_ratio"), std::string::npos);
  EXPECT_EQ(error_of(load({{"relief_ratio", 0.8}})), "");
  auto mat = nlohmann::json{{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
  mat["materials"]["lung"]["ct_stiffness_exponent"] = -1;
  EXPECT_NE(error_of(mat).find("ct_stiffness_exponent"), std::string::npos);
}

TEST(Scene, RegistrationDrivenSceneParses) {
  const auto sc = read_scene_file(std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/pipeline/scenes/registration_driven.json");
  ASSERT_EQ(sc.constraints.size(), 1u);
  EXPECT_EQ(sc.constraints[0]->type, "prescribed_displacement");
  const auto& eff = sc.effective["constraints"][0];  // the keys as read, defaults filled in
  EXPECT_TRUE(eff["surface_only"].get<bool>());
  EXPECT_TRUE(eff["include_open"].get<bool>());
  EXPECT_EQ(eff["profile"], "smoothstep");
  EXPECT_EQ(eff["ramp_s"].get<double>(), 0.9);
  EXPECT_TRUE(sc.loads.empty());
}

// The two lungs are separate bodies: a block whose halves are labels 1 and 2 has pairs within each
// half only, while a block of one label with a tumor (label 4) keeps its pairs across the labels.
TEST(Model, NoPairsBetweenTheTwoLungs) {
  auto ps = test::block(8, 4, 4, 5.0);
  std::vector<Material> mats(2);
  std::vector<int> of_label(256, -1);
  of_label[1] = 0;
  of_label[2] = 0;
  of_label[4] = 1;
  const Model one = build_model(ps, 2.1, mats, of_label);
  for (std::size_t i = 0; i < ps.size(); ++i) ps.label[i] = ps.x[i] > 20 ? 2 : 1;
  const Model two = build_model(ps, 2.1, mats, of_label);
  std::size_t across = 0;
  for_each_pair(two.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) { across += ps.label[i] != ps.label[j]; });
  EXPECT_EQ(across, 0u);
  EXPECT_GT(two.pairs_between_lungs_dropped, 0u);
  EXPECT_EQ(two.pairs.pairs() + two.pairs_between_lungs_dropped, one.pairs.pairs());
  for (std::size_t i = 0; i < ps.size(); ++i) ps.label[i] = ps.x[i] > 20 ? 4 : 1;
  const Model tumor = build_model(ps, 2.1, mats, of_label);
  EXPECT_EQ(tumor.pairs.pairs(), one.pairs.pairs());
  EXPECT_EQ(tumor.pairs_between_lungs_dropped, 0u);
  // The rows stay a valid upper list: every entry above the diagonal, rows sorted.
  for (std::size_t i = 0; i < two.n; ++i)
    for (auto q = two.pairs.start[i]; q < two.pairs.start[i + 1]; ++q) {
      EXPECT_GT(two.pairs.index[q], i);
      if (q > two.pairs.start[i]) { EXPECT_GT(two.pairs.index[q], two.pairs.index[q - 1]); }
    }
}

// A region's "top" is the anatomy's superior side (ParticleSet::superior_z): a constraint on the
// top 4 mm of a 5 x 5 x 5 block (or the top 0.2 of its 20 mm superior extent) holds its highest
// layer under the usual frame and its lowest when voxelize found the z axis flipped (superior_z =
// -1); bottom_fraction 0.3 (6 mm) holds the two layers at the other end.
TEST(Simulation, RegionTopFollowsTheSuperiorAxis) {
  struct Case {
    nlohmann::json region;
    bool top;
    std::size_t layers;
  };
  for (const auto& c :
       {Case{{{"top_mm", 4.0}}, true, 1}, Case{{{"top_fraction", 0.2}}, true, 1}, Case{{{"bottom_fraction", 0.3}}, false, 2}})
    for (double sup : {1.0, -1.0}) {
      auto ps = test::block(5, 5, 5, 5.0);
      ps.superior_z = sup;
      nlohmann::json fixed = c.region;
      fixed["type"] = "fixed";
      nlohmann::json j = {{"schema_version", 1},
                          {"time", {{"end_s", 0.1}}},
                          {"materials", {{"lung", test::material(780, 0.3, 960)}}},
                          {"constraints", nlohmann::json::array({fixed})}};
      Simulation sim(ps, test::scene(j));
      const auto& m = sim.model();
      double zlo = 1e300, zhi = -1e300;
      for (std::size_t i = 0; i < m.n; ++i) {
        zlo = std::min(zlo, m.Z[i]);
        zhi = std::max(zhi, m.Z[i]);
      }
      const double end = (sup > 0) == c.top ? zhi : zlo, dl = units::mm_to_si(5.0);
      std::size_t held = 0;
      for (std::size_t i = 0; i < m.n; ++i) {
        if (!m.fixed_mask[i]) continue;
        ++held;
        EXPECT_LT(std::fabs(m.Z[i] - end), (double(c.layers) - 0.5) * dl) << c.region.dump() << " superior_z " << sup;
      }
      EXPECT_EQ(held, 25u * c.layers) << c.region.dump() << " superior_z " << sup;
    }
}

// Tissue from the CT: with ct_stiffness_exponent p, a particle's E is E (f / f_ref)^p and its
// density 1000 f kg/m^3 (f = (HU + 1000) / 1000, f_ref the median), within the 5 % bands; without
// the particles' HU the scene is refused naming the key and the voxelize option.
TEST(Simulation, MaterialFromTheCtFollowsTheTissueFraction) {
  auto ps = test::block(4, 4, 4, 5.0);
  nlohmann::json j = {
      {"schema_version", 1},
      {"time", {{"end_s", 0.1}}},
      {"materials",
       {{"lung",
         {{"labels", {1}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.3}, {"density_kg_m3", 960}, {"ct_stiffness_exponent", 2}}}}}};
  try {
    Simulation bad(ps, test::scene(j));
    ADD_FAILURE() << "no HU, no error";
  } catch (const UsageError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("materials.lung.ct_stiffness_exponent"), std::string::npos) << w;
    EXPECT_NE(w.find("--ct"), std::string::npos) << w;
  }
  ps.hu.resize(ps.size());
  for (std::size_t i = 0; i < ps.size(); ++i) ps.hu[i] = float(-900 + 10 * double(i));  // f from 0.1 to 0.73
  std::vector<double> f(ps.size());
  for (std::size_t i = 0; i < ps.size(); ++i) f[i] = (ps.hu[i] + 1000.0) / 1000.0;
  auto sorted = f;
  std::sort(sorted.begin(), sorted.end());
  const double f_ref = sorted[sorted.size() / 2];
  Simulation sim(ps, test::scene(j));
  const auto& m = sim.model();
  double worst_e = 0, worst_rho = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    const auto& mt = m.materials[m.mat[i]];
    worst_e = std::max(worst_e, std::fabs(mt.youngs_modulus_pa / (780 * std::pow(f[i] / f_ref, 2)) - 1));
    worst_rho = std::max(worst_rho, std::fabs(mt.density_kg_m3 / (1000 * f[i]) - 1));
    EXPECT_NEAR(m.mass[i], mt.density_kg_m3 * m.volume[i], 1e-12);
  }
  std::printf("E from the CT: worst relative error %.3f, density %.3f over %zu particles in %zu bands\n", worst_e, worst_rho, m.n,
              m.materials.size() - 1);
  EXPECT_LT(worst_e, 0.051);  // one band is 5 % in f: E within 1.025^2 - 1
  EXPECT_LT(worst_rho, 0.026);
  EXPECT_GT(m.materials.size(), 20u);
}

// "ct_stiffness_without_ct": "uniform" (scenes run on CTs and on label maps alike): particles without
// HU keep the material as given (one material, E and rho as written), with HU it follows the CT as
// above. And a scene's material that no particle carries sets no time step: a block of label 1 with
// an absent label-4 material of 100 times its modulus gets the same step as without it.
TEST(Simulation, CtStiffnessWithoutACtStaysUniformAndAnAbsentMaterialSetsNoStep) {
  auto ps = test::block(4, 4, 4, 5.0);
  nlohmann::json j = {{"schema_version", 1},
                      {"time", {{"end_s", 0.1}}},
                      {"materials",
                       {{"lung",
                         {{"labels", {1}},
                          {"youngs_modulus_pa", 780},
                          {"poisson_ratio", 0.3},
                          {"density_kg_m3", 960},
                          {"ct_stiffness_exponent", 2},
                          {"ct_stiffness_without_ct", "uniform"}}}}}};
  Simulation plain(ps, test::scene(j));
  ASSERT_EQ(plain.model().materials.size(), 1u);
  EXPECT_EQ(plain.model().materials[0].youngs_modulus_pa, 780);
  EXPECT_EQ(plain.model().mass[0], 960 * plain.model().volume[0]);
  auto with_hu = ps;
  with_hu.hu.assign(ps.size(), -800.f);
  with_hu.hu[0] = -500.f;
  Simulation banded(with_hu, test::scene(j));
  EXPECT_GT(banded.model().materials.size(), 1u);
  json k = j;
  k["materials"]["lung"].erase("ct_stiffness_exponent");
  k["materials"]["lung"].erase("ct_stiffness_without_ct");
  Simulation alone(ps, test::scene(k));
  k["materials"]["tumor"] = test::material(78000, 0.45, 960, 0, {4});
  Simulation absent(ps, test::scene(k));
  EXPECT_EQ(absent.dt_info().omega_lattice, alone.dt_info().omega_lattice);
  EXPECT_EQ(absent.dt_info().dt_s, alone.dt_info().dt_s);
  EXPECT_GT(alone.dt_info().dt_s, 0);
}

// set_load_scale invalidates the forces velocity Verlet keeps from the last step: a free block
// under a uniform body force (no internal force in a rigid translation) gains g dt in the first
// step and 2 g dt in the next after the load is doubled (it gained 1.5 g dt with the stale force).
TEST(Simulation, LoadScaleRefreshesTheVerletForces) {
  const auto ps = test::block(3, 3, 3, 5.0);
  nlohmann::json j = {
      {"schema_version", 1},
      {"integrator", {{"type", "velocity_verlet"}, {"dt_s", 1e-3}}},
      {"time", {{"end_s", 1}}},
      {"materials", {{"lung", test::material(780, 0.3, 960)}}},
      {"loads", nlohmann::json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, 0, -2.0}}, {"profile", "constant"}}})}};
  Simulation sim(ps, test::scene(j));
  sim.step();
  const double v1 = sim.state().vz[13];
  EXPECT_NEAR(v1, -2.0e-3, 1e-12);
  sim.set_load_scale(2);
  sim.step();
  EXPECT_NEAR(sim.state().vz[13] - v1, -4.0e-3, 1e-9);
}

// RK4 with a rib cage books the work of the cage's position corrections (it read the forces of
// another integrator's buffer and booked 0): a block pushed outwards by a traction larger than the
// caps allow books the cage's work, and with it the energy balance closes (kinetic + strain +
// dissipated = external + constraint work, within 10 % of the external work).
TEST(Simulation, Rk4BooksTheRibCageWork) {
  const auto ps = test::block(4, 4, 4, 5.0);
  auto work = [&](const char* integ) {
    nlohmann::json j = {{"schema_version", 1},
                        {"integrator", {{"type", integ}, {"dt_s", 2e-4}}},
                        {"time", {{"end_s", 0.2}}},
                        {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}}},
                        {"loads", nlohmann::json::array({{{"type", "surface_radial"}, {"traction_pa", 300}, {"profile", "constant"}}})},
                        {"constraints", nlohmann::json::array({{{"type", "rib_cage"}, {"lr_mm", 0.05}, {"ap_mm", 0.05}}})}};
    Simulation sim(ps, test::scene(j));
    for (int k = 0; k < 400; ++k) sim.step();
    const auto e = sim.energies();
    const double gap = e.kinetic + e.strain + e.dissipated - e.external_work - e.constraint_work;
    std::printf("rib cage, %s: external %.3e J, constraint %.3e J, kinetic + strain + dissipated %.3e J, balance gap %.2e J\n", integ,
                e.external_work, e.constraint_work, e.kinetic + e.strain + e.dissipated, gap);
    return std::array<double, 3>{e.constraint_work, gap, e.external_work};
  };
  // Measured: rk4 books 4.8e-5 J and closes to 2 % of the external work (without the booking the
  // gap is 17 %); symplectic Euler's per-drift projection books 1.1e-4 J and leaves 18 % (noted).
  const auto w = work("rk4");
  EXPECT_GT(w[0], 0.0);
  EXPECT_LT(std::fabs(w[1]), 0.1 * w[2]);
  EXPECT_NE(work("symplectic_euler")[0], 0.0);
}

TEST(Scene, UnknownNamesListTheKnownOnes) {
  auto j = base();
  j["integrator"] = {{"type", "leapfrog"}};
  const auto m = usage_error(j);
  EXPECT_NE(m.find("integrator.type"), std::string::npos) << m;
  EXPECT_NE(m.find("semi_implicit"), std::string::npos) << m;
  j = base();
  j["loads"] = json::array({{{"type", "gravity"}}});
  EXPECT_NE(usage_error(j).find("surface_radial"), std::string::npos);
  j = base();
  j["formulation"] = {{"type", "sph"}};
  EXPECT_NE(usage_error(j).find("mps_song, tl_corrected"), std::string::npos);
}

TEST(Scene, PhysicalRangesAreChecked) {
  auto j = base();
  j["materials"]["lung"]["poisson_ratio"] = 0.5;
  auto m = usage_error(j);
  EXPECT_NE(m.find("materials.lung.poisson_ratio = 0.5 is out of range (-1, 0.5)"), std::string::npos) << m;
  j = base();
  j["materials"]["lung"]["youngs_modulus_pa"] = 0;
  EXPECT_NE(usage_error(j).find("youngs_modulus_pa"), std::string::npos);
  j = base();
  j["time"]["end_s"] = -1;
  EXPECT_NE(usage_error(j).find("time.end_s"), std::string::npos);
  j = base();
  j["time"]["end_s"] = "one";
  EXPECT_NE(usage_error(j).find("must be a number"), std::string::npos);
  j = base();
  j["materials"]["lung"]["youngs_modulus"] = 5;
  EXPECT_NE(usage_error(j).find("not a known key"), std::string::npos);
  j = base();
  j.erase("schema_version");
  EXPECT_NE(usage_error(j).find("schema_version"), std::string::npos);
}

TEST(Scene, EveryParticleLabelNeedsAMaterial) {
  auto ps = test::block(3, 3, 3, 5.0);
  ps.label[4] = 4;
  try {
    Simulation sim(ps, read_scene(base(), "scene.json", "."));
    FAIL();
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("label 4"), std::string::npos) << e.what(); }
}

TEST(Scene, ProfilesRampAsDeclared) {
  Profile p;
  p.kind = Profile::Kind::smoothstep;
  p.ramp_s = 2;
  EXPECT_DOUBLE_EQ(p.factor(0), 0);
  EXPECT_NEAR(p.factor(1), 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(p.factor(3), 1);
  p.kind = Profile::Kind::linear;
  EXPECT_NEAR(p.factor(0.5), 0.25, 1e-12);
  p.kind = Profile::Kind::csv;
  p.table = {{0, 0}, {1, 2}, {2, 0}};
  EXPECT_NEAR(p.factor(1.5), 1.0, 1e-12);
  EXPECT_NEAR(p.factor(5), 0.0, 1e-12);
}

TEST(Scene, ATermTheSceneDoesNotNameIsNotBuilt) {
  const auto ps = test::block(4, 4, 4, 5.0);
  Simulation a(ps, read_scene(base(), "scene.json", "."));
  EXPECT_FALSE(a.viscosity_on());
  EXPECT_TRUE(a.loads().empty());
  auto j = base();
  j["materials"]["lung"]["viscosity_m2_s"] = 0.013;
  Simulation b(ps, read_scene(j, "scene.json", "."));
  EXPECT_TRUE(b.viscosity_on());
}

TEST(Scene, ViscosityToleranceDefaultRangeAndOwner) {
  json j = base();
  j["integrator"] = {{"type", "semi_implicit"}};
  const auto sc = read_scene(j, "scene.json", ".");
  EXPECT_DOUBLE_EQ(sc.viscosity_tolerance, 1e-3);
  EXPECT_DOUBLE_EQ(sc.effective["integrator"]["viscosity_tolerance"].get<double>(), 1e-3);
  j["integrator"]["viscosity_tolerance"] = 0.5;
  EXPECT_NE(usage_error(j).find("viscosity_tolerance"), std::string::npos) << usage_error(j);
  j["integrator"] = {{"type", "symplectic_euler"}, {"viscosity_tolerance", 1e-4}};
  EXPECT_NE(usage_error(j).find("viscosity_tolerance"), std::string::npos) << usage_error(j);
}

// A run gives the same bits whatever team size the steps ran on (the tuner may change it between
// steps): the pair loop's slabs are cut once at set-up and every sum (energies, the viscosity's CG)
// is over fixed blocks. The set-up on two threads, then 30 semi-implicit steps with viscosity on
// one thread and on two.
TEST(Simulation, SameBitsOnAnyTeamSize) {
  const int before = omp_get_max_threads();
  omp_set_num_threads(2);
  const auto ps = test::block(14, 12, 10, 5.0);
  nlohmann::json j = {
      {"schema_version", 1},
      {"integrator", {{"type", "semi_implicit"}}},
      {"time", {{"end_s", 1}}},
      {"materials", {{"lung", test::material(780, 0.46, 960, 0.013)}}},
      {"loads", nlohmann::json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0.5, -1.0, -9.81}}, {"profile", "constant"}}})}};
  std::vector<double> xs[2];
  double energy[2];
  for (int t : {1, 2}) {
    omp_set_num_threads(2);
    Simulation sim(ps, test::scene(j));
    sim.thread_tuner().set_enabled(false);
    omp_set_num_threads(t);
    for (int k = 0; k < 30; ++k) sim.step();
    xs[t - 1] = sim.state().x;
    xs[t - 1].insert(xs[t - 1].end(), sim.state().vz.begin(), sim.state().vz.end());
    energy[t - 1] = sim.energies().kinetic + sim.energies().strain;
  }
  omp_set_num_threads(before);
  ASSERT_EQ(xs[0].size(), xs[1].size());
  EXPECT_EQ(std::memcmp(xs[0].data(), xs[1].data(), xs[0].size() * sizeof(double)), 0);
  EXPECT_EQ(energy[0], energy[1]);
  EXPECT_NE(xs[0][0], ps.x[0] * 1e-3);  // it moved
}
