// The registry is one: every registered formulation, integrator, load and constraint is built from
// its own keys by name, refuses a key that is not its own, and has a physics check of its own here
// (loads, integrators, profiles: this file; initial states, constraints, the time step and
// tl_corrected's: parts_physics_test.cpp) or in the validation tier (LAMMPS's habit: a test per style).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <sstream>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/registry.hpp"
#include "solver/simulation.hpp"
#include "solver_fixtures.hpp"
#include "registry_util.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

using namespace lungmps::regtest;

TEST(Registry, EveryEntryIsBuiltByItsNameFromItsOwnKeys) {
  auto ps = test::block(6, 6, 6, 5.0);
  for (auto& z : ps.z) z -= 12.5;  // centred, inside the fields below
  for (auto& x : ps.x) x -= 12.5;
  for (auto& y : ps.y) y -= 12.5;
  TargetSurfaces targets;
  targets.labels = {1};
  targets.sdf_mm.push_back(sphere_sdf(25));
  VectorVolume u(sphere_sdf(0).grid);
  for (auto& v : u.data) v = {0.5f, 0.f, 0.f};
  const std::string table = parts_table();
  for (const auto& e : formulations()) {
    auto j = base();
    j["formulation"] = {{"type", e.name}};
    Simulation sim(ps, test::scene(j));
    EXPECT_EQ(sim.formulation().name(), e.name);
    EXPECT_NE(table.find("`" + e.name + "`"), std::string::npos) << e.name;
  }
  for (const auto& e : integrators()) {
    auto j = base();
    j["integrator"] = {{"type", e.name}};
    Simulation sim(ps, test::scene(j));
    EXPECT_EQ(sim.integrator().name(), e.name);
    EXPECT_GT(sim.dt_info().dt_s, 0) << e.name;
    EXPECT_NE(table.find("`" + e.name + "`"), std::string::npos) << e.name;
  }
  for (const auto& e : loads()) {
    auto j = base();
    j["loads"] = json::array({load_of(e.name)});
    Simulation sim(ps, test::scene(j), &targets);
    ASSERT_EQ(sim.loads().size(), 1u) << e.name;
    EXPECT_EQ(sim.loads()[0]->type(), e.name);
    EXPECT_GT(sim.loads()[0]->particles(), 0u) << e.name;
    EXPECT_NE(table.find("`" + e.name + "`"), std::string::npos) << e.name;
    // A key of another part is not this one's: refused, naming it.
    j["loads"][0]["lr_mm"] = 2;
    try {
      test::scene(j);
      ADD_FAILURE() << e.name << " took lr_mm";
    } catch (const UsageError& err) { EXPECT_NE(std::string(err.what()).find("lr_mm"), std::string::npos) << err.what(); }
  }
  for (const auto& e : constraints()) {
    auto j = base();
    if (e.name == "mirror_clamp") j["integrator"] = {{"type", "relax"}};  // static answers only
    j["constraints"] = json::array({constraint_of(e.name)});
    Simulation sim(ps, test::scene(j), &targets, &u);
    ASSERT_EQ(sim.constraints().size(), 1u) << e.name;
    EXPECT_EQ(sim.constraints()[0]->type(), e.name);
    EXPECT_GT(sim.constraints()[0]->particles(), 0u) << e.name;
    EXPECT_NE(table.find("`" + e.name + "`"), std::string::npos) << e.name;
    j["constraints"][0]["traction_pa"] = 2;
    EXPECT_THROW(test::scene(j), UsageError) << e.name;
  }
  for (const auto& e : initial_conditions()) {
    auto j = base();
    json ic = {{"type", e.name}};
    if (e.name == "velocity") ic["velocity_m_s"] = {0, 0, 1e-3};
    if (e.name == "rigid_rotation") ic["angular_velocity_rad_s"] = {0, 0, 0.1};
    if (e.name == "bending_mode") ic.update({{"length_mm", 30}, {"end_velocity_m_s", 1e-3}});
    j["initial"] = json::array({ic});
    Simulation sim(ps, test::scene(j));
    double v2 = 0;
    for (std::size_t i = 0; i < sim.model().n; ++i)
      v2 += std::pow(sim.state().vx[i], 2) + std::pow(sim.state().vy[i], 2) + std::pow(sim.state().vz[i], 2);
    EXPECT_GT(v2, 0) << e.name;
    EXPECT_NE(table.find("`" + e.name + "`"), std::string::npos) << e.name;
    j["initial"][0]["traction_pa"] = 2;
    EXPECT_THROW(test::scene(j), UsageError) << e.name;
  }
  // An unknown name lists the table's names.
  auto j = base();
  j["loads"] = json::array({{{"type", "gravity"}}});
  try {
    test::scene(j);
    ADD_FAILURE();
  } catch (const UsageError& err) {
    const std::string w = err.what();
    for (const auto& e : loads()) EXPECT_NE(w.find(e.name), std::string::npos) << w;
  }
}

// body_force: a bar hanging under its own weight (nu = 0 with the lateral motion held: 1-D; the top
// layer fixed). The stress at a section is the weight below it, sigma(s) = rho g (X_e - s) with X_e
// the bar's free end face (N dl), so two interior layers at s1 < s2 separate by
// rho g / E ((X_e (s2 - s1) - (s2^2 - s1^2) / 2): the check stays clear of the ends, where a particle
// method's one-sided neighbourhoods differ from the continuum by a fraction of a spacing.
TEST(BodyForce, ABarStretchesUnderItsOwnWeight) {
  const int N = 21;
  const double dl = 5.0, E = 780, rho = 960, g = 0.05;  // g small: strains below 0.3 %, the linear regime
  const auto ps = test::block(N, 4, 4, dl);
  auto j = base(1);
  j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", "linear"}};
  j["materials"]["lung"] = test::material(E, 0.0, rho);
  j["integrator"] = {{"type", "relax"}, {"tolerance", 1e-9}};
  j["loads"] = json::array({{{"type", "body_force"}, {"acceleration_m_s2", {g, 0, 0}}, {"profile", "constant"}}});
  j["constraints"] =
      json::array({{{"type", "fixed"}, {"components", "yz"}},
                   {{"type", "fixed"}, {"components", "x"}, {"box_min_mm", {0, -1e3, -1e3}}, {"box_max_mm", {dl, 1e3, 1e3}}}});
  Simulation sim(ps, test::scene(j));
  while (!sim.relax_converged() && sim.state().step < 200000) sim.step();
  ASSERT_TRUE(sim.relax_converged());
  const auto& m = sim.model();
  auto layer_u = [&](int k) {  // mean x displacement of layer k (centre (k + 0.5) dl)
    double u = 0;
    int c = 0;
    for (std::size_t i = 0; i < m.n; ++i)
      if (std::fabs(m.X[i] * 1e3 - (k + 0.5) * dl) < 0.1 * dl) {
        u += sim.state().x[i] - m.X[i];
        ++c;
      }
    return u / c;
  };
  const int k1 = 5, k2 = 15;
  const double s1 = (k1 + 0.5) * dl * 1e-3, s2 = (k2 + 0.5) * dl * 1e-3, Xe = N * dl * 1e-3;
  const double want = rho * g / E * (Xe * (s2 - s1) - 0.5 * (s2 * s2 - s1 * s1));
  const double got = layer_u(k2) - layer_u(k1);
  std::printf("bar under its weight: layers %d-%d separate by %.5f mm, analytic %.5f mm (%+.3f %%), %ld steps\n", k1, k2, got * 1e3,
              want * 1e3, 100 * (got / want - 1), sim.state().step);
  EXPECT_NEAR(got / want, 1.0, 0.01);
}

// surface_radial "normal" is the nodal forces of the uniform stress T I in the formulation's own
// discretisation: for tl_corrected (first-order complete) their virial (1/3) sum F . (X - c) is
// T V on any particle set (to the basis's own 1e-6 strain), the pressure's; for mps_song it is 0.80-0.85 of it on the
// lungs (docs/study.md, the lung-shape traction case) and here on a lattice sphere, measured and
// bounded: the load under which mps_song's own body is uniformly strained, not the pressure.
TEST(SurfaceRadial, TheNormalLoadsVirialIsThePressureTimesTheVolumeForTlCorrected) {
  const auto ps = test::sphere(6.0, 5.0);
  for (const char* f : {"tl_corrected", "mps_song"}) {
    auto j = base(1);
    j["formulation"] = {{"type", f}};
    j["loads"] = json::array({{{"type", "surface_radial"}, {"traction_pa", 2.0}, {"direction", "normal"}, {"profile", "constant"}}});
    Simulation sim(ps, test::scene(j));
    const auto& m = sim.model();
    Forces F;
    F.resize(m.n, false);
    sim.add_external(sim.state(), 0, F);
    double virial = 0, V = 0, net[3] = {0, 0, 0};
    for (std::size_t i = 0; i < m.n; ++i) {
      virial += (F.fx[i] * m.X[i] + F.fy[i] * m.Y[i] + F.fz[i] * m.Z[i]) / 3;
      V += m.volume[i];
      net[0] += F.fx[i], net[1] += F.fy[i], net[2] += F.fz[i];
    }
    const double ratio = virial / (2.0 * V);
    std::printf("surface_radial normal, %s: virial / (T V) = %.6f over %zu particles, |net force| %.2e N\n", f, ratio, m.n,
                std::sqrt(net[0] * net[0] + net[1] * net[1] + net[2] * net[2]));
    if (std::string(f) == "tl_corrected") {
      EXPECT_NEAR(ratio, 1.0, 2e-6);  // the basis is taken at a strain of 1e-6 (svk: second order in it)
    } else {
      EXPECT_GT(ratio, 0.7);
      EXPECT_LT(ratio, 0.95);
    }
  }
}

// rib_cage: the surface particles' LR and AP displacement never exceeds its caps, while without it
// the same outward pressure carries them further.
TEST(RibCage, CapsTheSurfaceDisplacement) {
  const auto ps = test::block(8, 8, 8, 5.0);
  auto run = [&](bool cage) {
    auto j = base(0.3);
    j["loads"] = json::array({{{"type", "surface_radial"}, {"traction_pa", 60}, {"profile", "linear"}, {"ramp_s", 0.2}}});
    j["materials"]["lung"] = test::material(780, 0.3, 960, 0.013);
    if (cage) j["constraints"] = json::array({{{"type", "rib_cage"}, {"lr_mm", 0.3}, {"ap_mm", 0.4}}});
    Simulation sim(ps, test::scene(j));
    while (sim.state().t < 0.3 - 1e-12) sim.step();
    double ux = 0, uy = 0;
    for (std::size_t i = 0; i < sim.model().n; ++i)
      if (ps.surface[i]) {
        ux = std::max(ux, std::fabs(sim.state().x[i] - sim.model().X[i]));
        uy = std::max(uy, std::fabs(sim.state().y[i] - sim.model().Y[i]));
      }
    return std::make_pair(ux * 1e3, uy * 1e3);
  };
  const auto [fx, fy] = run(false);
  const auto [cx, cy] = run(true);
  std::printf("surface |u_x|, |u_y| max: free %.3f, %.3f mm; caged %.3f, %.3f mm (caps 0.3, 0.4)\n", fx, fy, cx, cy);
  EXPECT_GT(fx, 0.45);
  EXPECT_GT(fy, 0.45);
  EXPECT_LE(cx, 0.3 + 1e-9);
  EXPECT_LE(cy, 0.4 + 1e-9);
}

// rk4: fourth order in time. A free vibration of a block without viscosity, run to the same time
// at dt, dt/2 and dt/4: the differences between successive runs fall by 2^4 = 16 (symplectic
// Euler's positions are leapfrog's, second order: by 4).
TEST(Rk4, IsFourthOrderInTime) {
  const auto ps = test::block(6, 6, 6, 5.0);
  auto positions = [&](const std::string& integ, double dt, long steps) {
    auto j = base(steps * dt);
    j["integrator"] = {{"type", integ}, {"dt_s", dt}};
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    const double Lx = 6 * m.dl;
    for (std::size_t i = 0; i < m.n; ++i) {  // a smooth, non-rigid initial velocity
      s.vx[i] = 1e-4 * std::sin(M_PI * m.X[i] / Lx) * std::cos(M_PI * m.Y[i] / Lx);
      s.vy[i] = 1e-4 * std::cos(M_PI * m.Z[i] / Lx);
    }
    for (long k = 0; k < steps; ++k) sim.step();
    return s.x;
  };
  auto diff = [](const std::vector<double>& a, const std::vector<double>& b) {
    double d = 0;
    for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, std::fabs(a[i] - b[i]));
    return d;
  };
  auto base_sim = [&] {
    auto j = base(1);
    j["integrator"] = {{"type", "rk4"}};
    return Simulation(ps, test::scene(j)).dt_info().elastic_limit_s;
  };
  const double dt = 0.25 * base_sim();
  const long K = 40;
  for (const std::string integ : {"rk4", "symplectic_euler"}) {
    const auto a = positions(integ, dt, K), b = positions(integ, dt / 2, 2 * K), c = positions(integ, dt / 4, 4 * K);
    const double ratio = diff(a, b) / diff(b, c);
    std::printf("%s: successive differences %.3e, %.3e m, ratio %.2f\n", integ.c_str(), diff(a, b), diff(b, c), ratio);
    if (integ == "rk4") {
      EXPECT_GT(ratio, 12.0);
      EXPECT_LT(ratio, 20.0);
    } else {
      EXPECT_LT(ratio, 6.0);
    }
  }
}

// neo_hookean: for an affine deformation the corrected gradient is exact at every particle, so the
// strain energy is sum_a V_a psi(F) with psi = mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2, here at
// 20 % stretch and 10 % shear (far from the linear regime: svk's energy differs by more than 5 %).
TEST(NeoHookean, StrainEnergyOfAFiniteAffineDeformation) {
  const auto ps = test::block(6, 5, 4, 5.0);
  Eigen::Matrix3d F;
  F << 1.2, 0.1, 0, 0, 0.95, 0, 0, 0, 1.05;
  const double E = 780, nu = 0.3, lam = E * nu / ((1 + nu) * (1 - 2 * nu)), mu = E / (2 * (1 + nu));
  const double J = F.determinant(), I1 = (F.transpose() * F).trace();
  const double psi = 0.5 * mu * (I1 - 3) - mu * std::log(J) + 0.5 * lam * std::log(J) * std::log(J);
  const Eigen::Matrix3d Eg = 0.5 * (F.transpose() * F - Eigen::Matrix3d::Identity());
  const double psi_svk = 0.5 * lam * Eg.trace() * Eg.trace() + mu * (Eg.array() * Eg.array()).sum();
  double got[2];
  int k = 0;
  for (const char* model : {"neo_hookean", "svk"}) {
    auto j = base(1);
    j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", model}, {"hourglass_alpha", 0}};
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    test::map_positions(s, m, F);
    double V = 0;
    for (std::size_t i = 0; i < m.n; ++i) V += m.volume[i];
    got[k++] = sim.formulation().strain_energy(s) / V;
  }
  std::printf("affine F: psi neo-Hookean %.6f (analytic %.6f), svk %.6f (analytic %.6f) J/m^3\n", got[0], psi, got[1], psi_svk);
  EXPECT_NEAR(got[0] / psi, 1.0, 1e-9);
  EXPECT_NEAR(got[1] / psi_svk, 1.0, 1e-9);
  EXPECT_GT(std::fabs(psi_svk / psi - 1), 0.05);
}

// The csv profile read from its file: piecewise linear between the rows, held outside them.
TEST(Profile, CsvFileIsReadAndInterpolated) {
  const std::string path = testing::TempDir() + "lungmps_profile.csv";
  {
    std::ofstream f(path);
    f << "time_s,factor\n0,0\n0.5,1\n1.0,0.25\n";
  }
  auto j = base(1);
  j["loads"] = json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, 0, 1}}, {"profile", "csv"}, {"profile_csv", path}}});
  const auto sc = test::scene(j);
  const Profile& p = sc.loads[0]->profile;
  EXPECT_NEAR(p.factor(0.25), 0.5, 1e-12);
  EXPECT_NEAR(p.factor(0.75), 0.625, 1e-12);
  EXPECT_NEAR(p.factor(2.0), 0.25, 1e-12);
  {
    std::ofstream f(path);
    f << "time_s,factor\n0,0\n0.5,1\n0.4,0.25\n";
  }
  try {
    test::scene(j);
    ADD_FAILURE();
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("times must increase"), std::string::npos) << e.what(); }
}

// The README's table of parts is the registry's (`lungmps-simulate --parts`): every row of it
// appears in the README as printed.
TEST(Registry, TheReadmeTableIsTheRegistrys) {
  std::ifstream f(std::string(LUNGMPS_SOURCE_DIR_DEFAULT) + "/docs/stages/simulate.md");
  ASSERT_TRUE(f.good());
  const std::string readme((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::istringstream rows(parts_table());
  std::string row;
  int n = 0;
  while (std::getline(rows, row)) {
    EXPECT_NE(readme.find(row + "\n"), std::string::npos)
        << "docs/stages/simulate.md lacks the registry's row (run lungmps-simulate --parts):\n"
        << row;
    ++n;
  }
  EXPECT_EQ(n, 2 + int(formulations().size() + integrators().size() + loads().size() + constraints().size() + initial_conditions().size() +
                       growths().size()));
}
