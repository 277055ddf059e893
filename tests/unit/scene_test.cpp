#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include "particles/error.hpp"
#include "particles/neighbours.hpp"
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
json base() {
  return {{"schema_version", 1}, {"time", {{"end_s", 0.01}}}, {"materials", {{"lung", test::material(780, 0.46, 960)}}}};
}
std::string usage_error(const json& j) {
  try {
    read_scene(j, "scene.json", ".");
  } catch (const UsageError& e) {
    return e.what();
  }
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
  ASSERT_EQ(plain.loads.size(), 1u);
  ASSERT_EQ(capped.loads.size(), 1u);
  EXPECT_EQ(plain.loads[0].support_exponent, 0.0);
  EXPECT_EQ(capped.loads[0].support_exponent, 2.0);
  EXPECT_EQ(plain.loads[0].morph, "blend");
  EXPECT_EQ(plain.loads[0].relief_ratio, 0.8);
  EXPECT_EQ(capped.loads[0].relief_ratio, 0.0);
  EXPECT_EQ(capped.loads[0].max_pull_mm, plain.loads[0].max_pull_mm);
  auto load = [](const nlohmann::json& extra) {
    nlohmann::json l = {{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"max_pull_mm", 0.3}};
    l.update(extra);
    return nlohmann::json{{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}, {"loads", {l}}};
  };
  auto error_of = [](const nlohmann::json& j) {
    try {
      test::scene(j);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of(load({{"morph", "sideways"}})).find("morph"), std::string::npos);
  EXPECT_NE(error_of(load({{"support_exponent", 5}})).find("support_exponent"), std::string::npos);
  EXPECT_EQ(error_of(load({{"morph", "displacement"}, {"support_exponent", 2}})), "");
  EXPECT_NE(error_of(load({{"relief_ratio", 1.0}})).find("relief_ratio"), std::string::npos);   // [0, 1)
  EXPECT_NE(error_of(load({{"relief_ratio", -0.1}})).find("relief_ratio"), std::string::npos);
  EXPECT_EQ(error_of(load({{"relief_ratio", 0.8}})), "");
  auto mat = nlohmann::json{{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
  mat["materials"]["lung"]["ct_stiffness_exponent"] = -1;
  EXPECT_NE(error_of(mat).find("ct_stiffness_exponent"), std::string::npos);
}

TEST(Scene, RegistrationDrivenSceneParses) {
  const auto sc = read_scene_file(std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/pipeline/scenes/registration_driven.json");
  ASSERT_EQ(sc.constraints.size(), 1u);
  EXPECT_EQ(sc.constraints[0].type, "prescribed_displacement");
  EXPECT_TRUE(sc.constraints[0].surface_only);
  EXPECT_TRUE(sc.constraints[0].include_open);
  EXPECT_NEAR(sc.constraints[0].profile.factor(0.45), 0.5, 1e-12);  // smoothstep over 0.9 s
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
      if (q > two.pairs.start[i]) {
        EXPECT_GT(two.pairs.index[q], two.pairs.index[q - 1]);
      }
    }
}

// A region's "top" is the anatomy's superior side (ParticleSet::superior_z): a constraint on the
// top 6 mm of a 5 x 5 x 5 block holds its highest layer under the usual frame and its lowest when
// voxelize found the z axis flipped (superior_z = -1).
TEST(Simulation, RegionTopFollowsTheSuperiorAxis) {
  for (double sup : {1.0, -1.0}) {
    auto ps = test::block(5, 5, 5, 5.0);
    ps.superior_z = sup;
    nlohmann::json j = {{"schema_version", 1},
                        {"time", {{"end_s", 0.1}}},
                        {"materials", {{"lung", test::material(780, 0.3, 960)}}},
                        {"constraints", nlohmann::json::array({{{"type", "fixed"}, {"top_mm", 4.0}}})}};
    Simulation sim(ps, test::scene(j));
    const auto& m = sim.model();
    double zlo = 1e300, zhi = -1e300;
    for (std::size_t i = 0; i < m.n; ++i) {
      zlo = std::min(zlo, m.Z[i]);
      zhi = std::max(zhi, m.Z[i]);
    }
    std::size_t held = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      if (!m.fixed_mask[i]) continue;
      ++held;
      EXPECT_NEAR(m.Z[i], sup > 0 ? zhi : zlo, 1e-9) << "superior_z " << sup;
    }
    EXPECT_EQ(held, 25u);
  }
}

// Tissue from the CT: with ct_stiffness_exponent p, a particle's E is E (f / f_ref)^p and its
// density 1000 f kg/m^3 (f = (HU + 1000) / 1000, f_ref the median), within the 5 % bands; without
// the particles' HU the scene is refused naming the key and the voxelize option.
TEST(Simulation, MaterialFromTheCtFollowsTheTissueFraction) {
  auto ps = test::block(4, 4, 4, 5.0);
  nlohmann::json j = {{"schema_version", 1},
                      {"time", {{"end_s", 0.1}}},
                      {"materials", {{"lung", {{"labels", {1}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.3},
                                               {"density_kg_m3", 960}, {"ct_stiffness_exponent", 2}}}}}};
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
  EXPECT_LT(worst_e, 0.051);    // one band is 5 % in f: E within 1.025^2 - 1
  EXPECT_LT(worst_rho, 0.026);
  EXPECT_GT(m.materials.size(), 20u);
}

// set_load_scale invalidates the forces velocity Verlet keeps from the last step: a free block
// under a uniform body force (no internal force in a rigid translation) gains g dt in the first
// step and 2 g dt in the next after the load is doubled (it gained 1.5 g dt with the stale force).
TEST(Simulation, LoadScaleRefreshesTheVerletForces) {
  const auto ps = test::block(3, 3, 3, 5.0);
  nlohmann::json j = {{"schema_version", 1},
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
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("label 4"), std::string::npos) << e.what();
  }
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

// The pair loop visits every reference pair i < j exactly once, a row at a time, at any thread
// count, and sums per row in a fixed order; it refuses a list with full rows.
TEST(PairLoop, VisitsEveryPairOnceRowByRow) {
  const auto ps = test::sphere(6, 5.0);
  std::vector<double> x(ps.x), y(ps.y), z(ps.z);
  const auto full = build_neighbours(x.data(), y.data(), z.data(), ps.size(), 2.1 * 5.0);
  const auto nb = build_neighbours(x.data(), y.data(), z.data(), ps.size(), 2.1 * 5.0, Rows::upper);
  EXPECT_THROW(solver::PairLoop(full, 2), UsageError);
  for (int threads : {1, 2, 3}) {
    solver::PairLoop loop(nb, threads);
    std::vector<int> seen(nb.entries(), 0);  // each slot is written by the slab that holds its row
    std::vector<int> rows(ps.size(), 0);
    loop.run_rows([&](std::size_t i, std::uint64_t q0, std::uint64_t q1) {
      ++rows[i];
      EXPECT_EQ(q0, nb.start[i]);
      EXPECT_EQ(q1, nb.start[i + 1]);
      for (auto q = q0; q < q1; ++q) ++seen[q];
    });
    for (int r : rows) EXPECT_EQ(r, 1);
    for (int c : seen) EXPECT_EQ(c, 1);
    // Every pair of the full rows, i < j, is one slot of row i.
    std::size_t upper = 0;
    for (std::size_t i = 0; i < ps.size(); ++i)
      for (auto q = full.start[i]; q < full.start[i + 1]; ++q)
        if (full.index[q] > i) {
          ++upper;
          EXPECT_TRUE(std::binary_search(nb.index.begin() + long(nb.start[i]), nb.index.begin() + long(nb.start[i + 1]), full.index[q]));
        }
    EXPECT_EQ(upper, nb.entries());
    EXPECT_EQ(2 * nb.pairs(), full.entries());
    // Sums over rows: the pair count and a sum of i * j, the same at every call.
    auto sum = [&] {
      return loop.sum_rows<2>([&](std::size_t i, std::uint64_t q0, std::uint64_t q1, std::array<double, 2>& acc) {
        acc[0] += double(q1 - q0);
        for (auto q = q0; q < q1; ++q) acc[1] += 1e-3 * double(i) * double(nb.index[q]);
      });
    };
    const auto s1 = sum(), s2 = sum();
    EXPECT_EQ(s1[0], double(nb.pairs()));
    EXPECT_EQ(s1[1], s2[1]);
    EXPECT_GE(loop.slabs(), 1u);
    EXPECT_LE(loop.slabs(), std::size_t(2 * threads));
  }
}

// The three builds of mps_song's SIMD pair kernels (AVX-512, AVX2 + FMA, baseline x86-64) give the
// same forces and torques to round-off on a deformed, rotated state; an unknown build name is
// refused with the known ones. Builds this CPU cannot run are skipped, and say so.
TEST(PairKernels, EveryBuildGivesTheSameForces) {
  const auto ps = test::sphere(5, 5.0);
  const auto scene = test::scene({{"schema_version", 1},
                                  {"time", {{"end_s", 0.01}}},
                                  {"materials", {{"lung", test::material(780, 0.3, 960)}, {"tumor", test::material(7800, 0.45, 960, 0, {4})}}}});
  auto two = ps;
  for (std::size_t i = 0; i < two.size(); i += 3) two.label[i] = 4;  // two materials: the harmonic mean of mu
  solver::Simulation sim(two, scene);
  solver::State s = sim.state();
  std::uint64_t seed = 12345;
  auto rnd = [&] {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    s.x[i] += 4e-4 * rnd();
    s.y[i] += 4e-4 * rnd();
    s.z[i] += 4e-4 * rnd();
    const double q[4] = {1, 0.1 * rnd(), 0.1 * rnd(), 0.1 * rnd()};
    const double l = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    s.qw[i] = (i % 7 ? 1 : -1) * q[0] / l;  // some opposite signs: q and -q are one rotation
    s.qx[i] = q[1] / l;
    s.qy[i] = q[2] / l;
    s.qz[i] = q[3] / l;
  }
  std::vector<solver::Forces> got;
  std::vector<std::string> names;
  for (const std::string isa : {"base", "avx2", "avx512"}) {
    try {
      solver::set_pair_kernel_isa(isa);
    } catch (const UsageError& e) {
      std::printf("pair kernels: %s skipped (%s)\n", isa.c_str(), e.what());
      continue;
    }
    solver::Forces f;
    f.resize(s.x.size(), true);
    sim.formulation().forces(s, f);
    got.push_back(f);
    names.push_back(isa);
  }
  solver::set_pair_kernel_isa("auto");
  ASSERT_GE(got.size(), 1u);
  double fmax = 0, tmax = 0;
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    fmax = std::max(fmax, std::fabs(got[0].fx[i]) + std::fabs(got[0].fy[i]) + std::fabs(got[0].fz[i]));
    tmax = std::max(tmax, std::fabs(got[0].tx[i]) + std::fabs(got[0].ty[i]) + std::fabs(got[0].tz[i]));
  }
  ASSERT_GT(fmax, 0.0);
  ASSERT_GT(tmax, 0.0);
  for (std::size_t k = 1; k < got.size(); ++k) {
    double df = 0, dt = 0;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      df = std::max({df, std::fabs(got[k].fx[i] - got[0].fx[i]), std::fabs(got[k].fy[i] - got[0].fy[i]), std::fabs(got[k].fz[i] - got[0].fz[i])});
      dt = std::max({dt, std::fabs(got[k].tx[i] - got[0].tx[i]), std::fabs(got[k].ty[i] - got[0].ty[i]), std::fabs(got[k].tz[i] - got[0].tz[i])});
    }
    std::printf("pair kernels: %s against base: max force difference %.2e of %.2e, torque %.2e of %.2e\n", names[k].c_str(), df, fmax, dt, tmax);
    EXPECT_LT(df, 1e-11 * fmax);
    EXPECT_LT(dt, 1e-11 * tmax);
  }
  try {
    solver::set_pair_kernel_isa("sse9");
    FAIL() << "an unknown build was accepted";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("auto, avx512, avx2, base"), std::string::npos) << e.what();
  }
}

// The viscosity CG's tolerance: 1e-3 by default for semi_implicit, written back with the effective
// parameters, range-checked, and not a key of the other integrators.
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

// The implicit viscosity update solves (M - dt C) v = M v* (backward Euler), with the matrix stored
// once per pair and applied by gather and scatter: checked against the explicit viscous force,
// which evaluates the same operator pair by pair in double precision, on a two-material sphere with
// random velocities and some components prescribed.
TEST(Viscosity, ImplicitUpdateSolvesTheBackwardEulerSystem) {
  auto ps = test::sphere(4, 5.0);
  for (std::size_t i = 0; i < ps.size(); ++i)
    if (ps.x[i] > 3) ps.label[i] = 4;
  std::vector<Material> mats(2);
  mats[0].viscosity_m2_s = 0.013;
  mats[1].viscosity_m2_s = 0.13;  // a ten times more viscous second material
  mats[1].density_kg_m3 = 1100;
  std::vector<int> of_label(256, -1);
  of_label[1] = 0;
  of_label[4] = 1;
  Model m = build_model(ps, 2.1, mats, of_label);
  for (std::size_t i = 0; i < m.n; i += 7) m.fixed_mask[i] = std::uint8_t(1u << (i % 3));  // one component held
  Viscosity visc(m);
  State s;
  s.vx.resize(m.n);
  s.vy.resize(m.n);
  s.vz.resize(m.n);
  std::uint64_t seed = 7;
  auto rnd = [&] {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  for (std::size_t i = 0; i < m.n; ++i) {
    s.vx[i] = 1e-2 * rnd();
    s.vy[i] = 1e-2 * rnd();
    s.vz[i] = 1e-2 * rnd();
  }
  const State star = s;
  const double dt = 20.0 / visc.max_rate();  // 20 times the explicit limit's scale: a stiff solve
  visc.implicit_update(s, dt, 1e-12);
  EXPECT_GT(visc.last_iterations(), 3);
  Forces f;
  f.resize(m.n, false);
  const double power = visc.add_forces(s, f);
  EXPECT_LT(power, 0);  // the viscous force dissipates
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    const double v[3] = {s.vx[i], s.vy[i], s.vz[i]}, v0[3] = {star.vx[i], star.vy[i], star.vz[i]};
    const double fv[3] = {f.fx[i], f.fy[i], f.fz[i]};
    for (int c = 0; c < 3; ++c) {
      if (m.fixed_mask[i] & (1u << c)) {
        EXPECT_EQ(v[c], 0.0) << "a prescribed component ends at rest";
        continue;
      }
      // M v - dt C v = M v*, where C v is the explicit viscous force (its prescribed neighbours at rest).
      worst = std::max(worst, std::fabs(m.mass[i] * v[c] - dt * fv[c] - m.mass[i] * v0[c]));
      scale = std::max(scale, std::fabs(m.mass[i] * v0[c]));
    }
  }
  std::printf("implicit viscosity: %d CG iterations, backward-Euler residual %.2e of |M v*|\n", visc.last_iterations(), worst / scale);
  // The matrix holds dt c_ij in single precision: a relative error of about 1e-7 per coefficient.
  EXPECT_LT(worst / scale, 1e-6) << worst << " of " << scale;
  // A solve that changed nothing would leave a residual of order dt |C v*| ~ M v*.
  double moved = 0;
  for (std::size_t i = 0; i < m.n; ++i) moved = std::max(moved, std::fabs(s.vx[i] - star.vx[i]));
  EXPECT_GT(moved, 1e-3);
}

// The fold forecast: linear in the log-strain distance to the limit, a warning once a quarter of the
// way there and heading there before the end.
TEST(FoldForecast, ExtrapolatesTheLogStrainToTheLimit) {
  using lungmps::solver::forecast_fold;
  // Compressed from 0.5 to 0.35 in 0.1 s towards 0.2: g = ln 2.5 -> ln 1.75, hit at t1 + ln 1.75 * 0.1 / ln(2.5 / 1.75).
  auto f = forecast_fold(0.3, 0.5, 0.4, 0.35, 0.2, 1.3);
  EXPECT_NEAR(f.t_hit_s, 0.4 + std::log(1.75) * 0.1 / std::log(2.5 / 1.75), 1e-12);
  EXPECT_TRUE(f.warn);  // 0.35 < 0.2^(1/4) = 0.669, hit at 0.56 s, within three intervals and before 1.3 s
  // From 0.5 to 0.4: hit at 0.71 s, beyond three intervals (0.7 s): forecast, not warned.
  f = forecast_fold(0.3, 0.5, 0.4, 0.4, 0.2, 1.3);
  EXPECT_NEAR(f.t_hit_s, 0.4 + std::log(2.0) * 0.1 / std::log(1.25), 1e-12);
  EXPECT_FALSE(f.warn);
  // Not yet a quarter of the way (0.7 > 0.669): no warning, the time still forecast.
  f = forecast_fold(0.3, 0.8, 0.4, 0.7, 0.2, 1.3);
  EXPECT_FALSE(f.warn);
  EXPECT_LT(f.t_hit_s, 1e9);
  // Recovering, or heading there after the end: no warning.
  EXPECT_FALSE(forecast_fold(0.3, 0.3, 0.4, 0.35, 0.2, 1.3).warn);
  EXPECT_TRUE(std::isinf(forecast_fold(0.3, 0.3, 0.4, 0.35, 0.2, 1.3).t_hit_s));
  EXPECT_FALSE(forecast_fold(1.1, 0.3, 1.2, 0.28, 0.2, 1.3).warn);  // would hit at 1.69 s, after the end
  EXPECT_TRUE(forecast_fold(1.0, 0.3, 1.1, 0.25, 0.2, 1.3).warn);   // hits at 1.22 s, before it
  // Stretch towards 3: from 1.8 to 2.2 in 0.1 s (past 3^(1/4) = 1.32).
  f = forecast_fold(0.3, 1.8, 0.4, 2.2, 3.0, 1.3);
  EXPECT_NEAR(f.t_hit_s, 0.4 + std::log(3 / 2.2) * 0.1 / (std::log(3 / 1.8) - std::log(3 / 2.2)), 1e-12);
  EXPECT_TRUE(f.warn);
  // A compression ratio is not heading for the stretch limit.
  EXPECT_FALSE(forecast_fold(0.3, 0.6, 0.4, 0.5, 3.0, 1.3).warn);
}

// The thread tuner (solver/threads.hpp) on synthetic step times: on an "idle" machine (the full
// team 1 ms a step, one thread 1.8 ms) it stays on the full team and probes one thread on under
// 3 % of the steps; on a "loaded" one (the full team 2.5 ms, one thread 1.5 ms) it moves to one
// thread within its first window and probe and stays there (under 5 % of the steps on the team);
// when the load goes away it moves back. Off, every step runs on the full team.
TEST(ThreadTuner, KeepsTheFasterTeamSizeAndProbesRarely) {
  ThreadTuner tu(2);
  auto run = [&](int steps, double full_s, double one_s) {
    long one = 0;
    for (int k = 0; k < steps; ++k) {
      const int t = tu.threads();
      one += t == 1;
      tu.record(t == 1 ? one_s : full_s);
    }
    return double(one) / steps;
  };
  EXPECT_LT(run(20000, 1e-3, 1.8e-3), 0.03);
  EXPECT_EQ(tu.switches(), 0);
  EXPECT_GT(run(20000, 2.5e-3, 1.5e-3), 0.95);
  EXPECT_EQ(tu.switches(), 1);
  EXPECT_LT(run(20000, 1e-3, 1.8e-3), 0.1);
  EXPECT_EQ(tu.switches(), 2);
  EXPECT_EQ(tu.threads(), 2);
  tu.set_enabled(false);
  EXPECT_EQ(run(1000, 2.5e-3, 1.5e-3), 0.0);
  ThreadTuner single(1);
  EXPECT_EQ(single.threads(), 1);
  EXPECT_FALSE(single.enabled());
}

// A run gives the same bits whatever team size the steps ran on (the tuner may change it between
// steps): the pair loop's slabs are cut once at set-up and every sum (energies, the viscosity's CG)
// is over fixed blocks. The set-up on two threads, then 30 semi-implicit steps with viscosity on
// one thread and on two.
TEST(Simulation, SameBitsOnAnyTeamSize) {
  const int before = omp_get_max_threads();
  omp_set_num_threads(2);
  const auto ps = test::block(14, 12, 10, 5.0);
  nlohmann::json j = {{"schema_version", 1},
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
