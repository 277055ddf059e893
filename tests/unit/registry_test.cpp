// The registry is one: every registered formulation, integrator, load and constraint is built from
// its own keys by name, refuses a key that is not its own, and has a physics check of its own here
// or in the validation tier (LAMMPS's habit: a test per style).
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

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

namespace {

json base(double end_s = 0.05) {
  return {{"schema_version", 1}, {"time", {{"end_s", end_s}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
}

// The minimal keys of each load and constraint.
json load_of(const std::string& type) {
  if (type == "surface_radial") return {{"type", type}, {"traction_pa", 10}};
  if (type == "bottom_pressure") return {{"type", type}, {"pressure_pa", 10}};
  if (type == "surface_traction") return {{"type", type}, {"traction_pa", 10}, {"direction", {1, 0, 0}}};
  if (type == "body_force") return {{"type", type}, {"acceleration_m_s2", {0, 0, -9.81}}};
  if (type == "target_surface") return {{"type", type}, {"stiffness_pa_per_mm", 100}};
  return {{"type", type}};
}
json constraint_of(const std::string& type) {
  if (type == "fixed") return {{"type", type}, {"components", "z"}};
  if (type == "mirror_clamp") return {{"type", type}, {"point_mm", {0, 0, -7.5}}, {"normal", {0, 0, 1}}};  // on a cell face
  return {{"type", type}};
}

// A sphere of radius r (mm) as a signed distance on a 2 mm grid over [-40, 40] mm^3.
Volume<float> sphere_sdf(double r) {
  return test::sampled_field(41, 2.0, -40.0, [r](double x, double y, double z) { return std::sqrt(x * x + y * y + z * z) - r; });
}

}  // namespace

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

// Initial conditions: a uniform velocity on a free block translates it rigidly (no internal force:
// x = X + v t to rounding, momentum kept); a rigid rotation about the centroid carries no net
// momentum and v = w x r; a bending mode carries none either and reads V at the ends; a fixed
// component stays at rest.
TEST(Initial, VelocityRotationAndBendingMode) {
  const auto ps = test::block(6, 4, 4, 5.0);
  {
    auto j = base(0.05);
    j["integrator"] = {{"type", "symplectic_euler"}};
    j["initial"] = json::array({{{"type", "velocity"}, {"velocity_m_s", {1e-3, 0, -2e-3}}}});
    Simulation sim(ps, test::scene(j));
    while (sim.state().t < 0.05 - 1e-12) sim.step();
    const auto& m = sim.model();
    const auto& s = sim.state();
    double worst = 0;
    for (std::size_t i = 0; i < m.n; ++i)
      worst =
          std::max({worst, std::fabs(s.x[i] - m.X[i] - 1e-3 * s.t), std::fabs(s.z[i] - m.Z[i] + 2e-3 * s.t), std::fabs(s.y[i] - m.Y[i])});
    EXPECT_LT(worst, 1e-12) << "a uniform velocity is a rigid translation";
  }
  {
    auto j = base();
    j["initial"] = json::array({{{"type", "rigid_rotation"}, {"angular_velocity_rad_s", {0, 0, 0.2}}}});
    Simulation sim(ps, test::scene(j));
    const auto& m = sim.model();
    const auto& s = sim.state();
    double p[3] = {0, 0, 0}, cx = 0, cy = 0;
    for (std::size_t i = 0; i < m.n; ++i) cx += m.X[i] / double(m.n), cy += m.Y[i] / double(m.n);
    for (std::size_t i = 0; i < m.n; ++i) {
      p[0] += m.mass[i] * s.vx[i];
      p[1] += m.mass[i] * s.vy[i];
      p[2] += m.mass[i] * s.vz[i];
      EXPECT_NEAR(s.vx[i], -0.2 * (m.Y[i] - cy), 1e-15);
      EXPECT_NEAR(s.vy[i], 0.2 * (m.X[i] - cx), 1e-15);
    }
    EXPECT_LT(std::fabs(p[0]) + std::fabs(p[1]) + std::fabs(p[2]), 1e-15);
  }
  {
    const double L = 30;  // mm: the block's length along x (6 cells of 5 mm)
    auto j = base();
    j["initial"] =
        json::array({{{"type", "bending_mode"}, {"axis", "x"}, {"direction", "z"}, {"length_mm", L}, {"end_velocity_m_s", 1e-3}}});
    j["constraints"] = json::array({{{"type", "fixed"}, {"components", "z"}, {"box_min_mm", {0, 0, 0}}, {"box_max_mm", {5, 5, 5}}}});
    Simulation sim(ps, test::scene(j));
    const auto& m = sim.model();
    const auto& s = sim.state();
    const double bL = 4.730040745, sg = (std::cosh(bL) - std::cos(bL)) / (std::sinh(bL) - std::sin(bL));
    auto mode = [&](double x) { return 0.5 * (std::cosh(bL * x) + std::cos(bL * x) - sg * (std::sinh(bL * x) + std::sin(bL * x))); };
    EXPECT_NEAR(mode(0.0), 1.0, 1e-12);  // V at both ends
    EXPECT_NEAR(mode(1.0), 1.0, 1e-9);
    double pz = 0, held = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      if (m.fixed_mask[i] & 4) {
        held = std::max(held, std::fabs(s.vz[i]));
        continue;
      }
      EXPECT_NEAR(s.vz[i], 1e-3 * mode(units::si_to_mm(m.X[i]) / L), 1e-15);
      EXPECT_EQ(s.vx[i], 0.0);
    }
    EXPECT_EQ(held, 0.0);
    // No net momentum: the mode is orthogonal to the rigid ones (over the free particles here, up
    // to the nodal quadrature of 6 points along the length).
    for (std::size_t i = 0; i < m.n; ++i) pz += s.vz[i];
    std::printf("bending mode: mean v_z %.3e m/s (V 1e-3)\n", pz / double(m.n));
    EXPECT_LT(std::fabs(pz) / double(m.n), 5e-5);  // a uniform field would read 1e-3
  }
}

// centroid_path: a block whose end surface's centroid lies 5 mm above its start surface's (two
// spheres of 20 mm) is translated with it: at the end of the ramp the particles' mass centroid has
// moved 5 mm in z (the voxel centroids' shift, to 1e-6 mm) and, with components "z", nothing in x or y; the
// energy balance holds the work it booked.
TEST(CentroidPath, TheLabelsCentroidFollowsItsTargetsShift) {
  auto ps = test::block(6, 6, 6, 5.0);
  for (std::size_t i = 0; i < ps.size(); ++i) ps.x[i] -= 15, ps.y[i] -= 15, ps.z[i] -= 15;
  TargetSurfaces t;
  t.labels = {1};
  t.start_sdf_mm.push_back(
      test::sampled_field(41, 2.0, -40.0, [](double x, double y, double z) { return std::sqrt(x * x + y * y + z * z) - 20; }));
  t.sdf_mm.push_back(
      test::sampled_field(41, 2.0, -40.0, [](double x, double y, double z) { return std::sqrt(x * x + y * y + (z - 5) * (z - 5)) - 20; }));
  auto j = base(0.3);
  j["constraints"] = json::array({{{"type", "centroid_path"}, {"components", "z"}, {"profile", "smoothstep"}, {"ramp_s", 0.2}}});
  Simulation sim(ps, test::scene(j), &t);
  while (sim.state().t < 0.3 - 1e-12) sim.step();
  const auto& m = sim.model();
  const auto& s = sim.state();
  double d[3] = {0, 0, 0}, mass = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    mass += m.mass[i];
    d[0] += m.mass[i] * (s.x[i] - m.X[i]);
    d[1] += m.mass[i] * (s.y[i] - m.Y[i]);
    d[2] += m.mass[i] * (s.z[i] - m.Z[i]);
  }
  std::printf("centroid_path: shift (%.3e, %.3e, %.6f) mm\n", units::si_to_mm(d[0] / mass), units::si_to_mm(d[1] / mass),
              units::si_to_mm(d[2] / mass));
  EXPECT_NEAR(units::si_to_mm(d[2] / mass), 5.0, 1e-6);
  EXPECT_LT(std::fabs(units::si_to_mm(d[0] / mass)) + std::fabs(units::si_to_mm(d[1] / mass)), 1e-9);
  const auto e = sim.energies();
  EXPECT_NEAR(e.external_work + e.constraint_work, e.kinetic + e.strain + e.dissipated,
              1e-3 * std::max(1e-12, std::fabs(e.constraint_work)));
}

// target_surface is a spring on each pulled particle (k |A_i|), and the time step includes it: a block
// pulled to its own cell surface (start and end fields the same: no pull at rest) by a spring 30 times
// stiffer than its elasticity measures the spring's frequency, sqrt(max k |A_i| / m_i), and thrown
// sideways it oscillates on its springs without gaining energy. Before the spring entered the step
// (the elastic step alone: omega dt about 50 for this pull) the same run grew without bound.
TEST(TimeStep, ATargetPullsSpringSetsTheStep) {
  auto ps = test::block(6, 6, 6, 5.0);
  for (std::size_t i = 0; i < ps.size(); ++i) ps.x[i] -= 12.5, ps.y[i] -= 12.5, ps.z[i] -= 12.5;
  // The block's cell surface: a cube of half-width 15 mm (sampled as a box distance).
  const auto box = [](double x, double y, double z) {
    const double q[3] = {std::fabs(x) - 15, std::fabs(y) - 15, std::fabs(z) - 15};
    const double out = std::hypot(std::max(q[0], 0.0), std::max(q[1], 0.0), std::max(q[2], 0.0));
    return out + std::min(std::max({q[0], q[1], q[2]}), 0.0);
  };
  TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm.push_back(test::sampled_field(41, 1.0, -20.0, box));
  t.start_sdf_mm.push_back(test::sampled_field(41, 1.0, -20.0, box));
  auto j = base(0.02);
  j["integrator"] = {{"type", "symplectic_euler"}, {"safety", 0.8}};
  const double elastic = Simulation(ps, test::scene(j)).dt_info().omega_max;
  j["loads"] = json::array({{{"type", "target_surface"}, {"stiffness_pa_per_mm", 2e6}, {"profile", "constant"}}});
  j["initial"] = json::array({{{"type", "velocity"}, {"velocity_m_s", {1e-3, 0, 0}}}});
  Simulation sim(ps, test::scene(j), &t);
  const auto& dt = sim.dt_info();
  std::printf("target pull's spring: omega elastic %.0f rad/s, the spring alone %.0f, measured together %.0f, used %.0f; %ld steps\n",
              elastic, dt.omega_loads, dt.omega_measured, dt.omega_max, sim.total_steps());
  ASSERT_GT(dt.omega_loads, 30 * elastic);
  // The spring dominates: the highest frequency is the stiffest spring's, up to the elasticity beside it.
  EXPECT_GT(dt.omega_measured, 0.97 * dt.omega_loads);
  EXPECT_LT(dt.omega_measured, std::hypot(dt.omega_loads, elastic));
  EXPECT_NEAR(dt.omega_max, 1.1 * dt.omega_measured, 1e-9 * dt.omega_max);
  // Stable, symplectic Euler's kinetic energy swings at most 1 / (1 - (omega dt / 2)^2) times its start
  // (2.1 at omega dt = 0.8 x 2 x 0.91), the same in the second half of the run as in the first;
  // unstable, it grows without bound.
  const double k0 = sim.energies().kinetic;
  double first = 0, second = 0;
  while (sim.state().t < 0.02 - 1e-12) {
    sim.step();
    double& top = sim.state().t < 0.01 ? first : second;
    top = std::max(top, sim.energies().kinetic);
  }
  const double w_dt = dt.omega_measured * dt.dt_s;
  std::printf("target pull's spring: kinetic energy %.3e J at the start, at most %.3e / %.3e J in the two halves (omega dt %.2f)\n", k0,
              first, second, w_dt);
  EXPECT_GT(k0, 0);
  EXPECT_LT(std::max(first, second), 1.02 / (1 - 0.25 * w_dt * w_dt) * k0);
  EXPECT_LT(second, 1.05 * first);
}

// Every constraint can select the surface only: fixed with surface_only holds the block's surface
// particles and leaves its interior free.
TEST(Fixed, SurfaceOnlyHoldsTheSurfaceParticles) {
  const auto ps = test::block(5, 5, 5, 5.0);
  auto j = base();
  j["constraints"] = json::array({{{"type", "fixed"}, {"surface_only", true}}});
  Simulation sim(ps, test::scene(j));
  std::size_t held = 0, surface = 0;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    surface += ps.surface[i] != 0;
    held += sim.model().fixed_mask[i] == 7;
    EXPECT_EQ(sim.model().fixed_mask[i] == 7, ps.surface[i] != 0) << i;
  }
  EXPECT_EQ(held, surface);
  EXPECT_EQ(held, 125u - 27u);  // the 3 x 3 x 3 interior is free
}

// compression_limit: two face neighbours of a block at rest in its reference state, thrown at each
// other at 2 m/s each, would end the step at 0.2 of their spacing; they end it at min_ratio, with
// the momentum kept and the kinetic energy of their approach, (1/2) (m/2) (4 m/s)^2, booked as
// dissipated; a run in which no pair gets that short has the same bits as one without it.
// mirror_clamp: the particles behind the plane are the odd reflection of their mirror images
// (u_g = -u_image, v_g = -v_image) at every step, whatever the load does; a plane off the cell
// faces (ghosts without an image) is refused naming a particle, and so is a dynamic integrator
// (the ghosts' coupling is not variational: a dynamic run gains energy until it tears) unless
// "variational" (tl_corrected only).
TEST(MirrorClamp, GhostsAreTheOddReflectionOfTheirImages) {
  auto ps = test::block(4, 4, 6, 5.0);
  for (auto& z : ps.z) z -= 10.0;  // two layers behind z = 0 (centres -7.5, -2.5 mm)
  auto j = base();
  j["integrator"] = {{"type", "relax"}, {"tolerance", 1e-6}};
  j["constraints"] = json::array({{{"type", "mirror_clamp"}, {"point_mm", {0, 0, 0}}, {"normal", {0, 0, 1}}}});
  j["loads"] = json::array({{{"type", "body_force"}, {"acceleration_m_s2", {3, -2, 1}}}});
  Simulation sim(ps, test::scene(j));
  for (int k = 0; k < 40; ++k) sim.step();  // mid-relaxation: the ghosts follow a moving body
  const auto& m = sim.model();
  const auto& s = sim.state();
  int ghosts = 0;
  double worst = 0, moved = 0;
  for (std::size_t g = 0; g < m.n; ++g) {
    if (m.Z[g] >= 0) {
      moved = std::max(moved, std::fabs(s.x[g] - m.X[g]));
      continue;
    }
    ++ghosts;
    for (std::size_t p = 0; p < m.n; ++p) {
      if (std::fabs(m.X[p] - m.X[g]) > 1e-9 || std::fabs(m.Y[p] - m.Y[g]) > 1e-9 || std::fabs(m.Z[p] + m.Z[g]) > 1e-9) continue;
      worst = std::max({worst, std::fabs((s.x[g] - m.X[g]) + (s.x[p] - m.X[p])), std::fabs((s.y[g] - m.Y[g]) + (s.y[p] - m.Y[p])),
                        std::fabs((s.z[g] - m.Z[g]) + (s.z[p] - m.Z[p])), std::fabs(s.vx[g] + s.vx[p]), std::fabs(s.vz[g] + s.vz[p])});
    }
  }
  std::printf("mirror_clamp: %d ghosts, largest |u_g + u_image| or |v_g + v_image| %.3e, the body's largest |u_x| %.3e m\n", ghosts, worst,
              moved);
  EXPECT_EQ(ghosts, 32);
  EXPECT_GT(moved, 1e-7);  // the load moved the body: the check is not of a body at rest
  EXPECT_LT(worst, 1e-15);
  auto off = j;
  off["constraints"][0]["point_mm"] = {0, 0, 1.0};  // not on a cell face
  try {
    Simulation bad(ps, test::scene(off));
    ADD_FAILURE() << "a mirror clamp without images was accepted";
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("no mirror image"), std::string::npos) << e.what(); }
  // "unmirrored": "hold": the plane at z = 10 mm leaves two layers in front (12.5, 17.5 mm), so the two
  // deepest layers behind it (-7.5, -2.5 mm) have no image and are held where they are.
  auto hold = j;
  hold["constraints"][0]["point_mm"] = {0, 0, 10.0};
  hold["constraints"][0]["unmirrored"] = "hold";
  Simulation held(ps, test::scene(hold));
  for (int k = 0; k < 40; ++k) held.step();
  EXPECT_EQ(held.constraints()[0]->particles(), 64u);
  std::size_t still = 0;
  for (std::size_t i = 0; i < m.n; ++i)
    if (held.model().Z[i] < 0) {
      EXPECT_EQ(held.model().fixed_mask[i], 7);
      still += held.state().x[i] == held.model().X[i] && held.state().z[i] == held.model().Z[i];
    }
  EXPECT_EQ(still, 32u);
  auto dynamic = j;
  dynamic["integrator"] = {{"type", "symplectic_euler"}};
  auto variational = dynamic;
  variational["constraints"][0]["variational"] = true;  // needs tl_corrected
  EXPECT_THROW(test::scene(variational), UsageError);
  variational["formulation"] = {{"type", "tl_corrected"}};
  EXPECT_NO_THROW(test::scene(variational));
  try {
    test::scene(dynamic);
    ADD_FAILURE() << "a mirror clamp with a dynamic integrator was accepted";
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("needs the relax integrator"), std::string::npos) << e.what(); }
}

TEST(CompressionLimit, HoldsAPairAtItsRatioKeepsMomentumAndBooksTheEnergy) {
  const auto ps = test::block(4, 4, 4, 5.0);
  auto j = base(1e-3);
  j["integrator"] = {{"type", "symplectic_euler"}, {"dt_s", 1e-3}};
  auto with = j;
  with["constraints"] = json::array({{{"type", "compression_limit"}, {"min_ratio", 0.5}}});
  Simulation sim(ps, test::scene(with));
  auto& s = sim.state();
  const auto& m = sim.model();
  std::size_t a = m.n, b = m.n;  // (1,1,1) and (2,1,1): face neighbours along x
  for (std::size_t i = 0; i < m.n; ++i) {
    const long ix = std::lround(m.X[i] / m.dl), iy = std::lround(m.Y[i] / m.dl), iz = std::lround(m.Z[i] / m.dl);
    if (iy == 1 && iz == 1 && ix == 1) a = i;
    if (iy == 1 && iz == 1 && ix == 2) b = i;
  }
  ASSERT_LT(a, m.n);
  ASSERT_LT(b, m.n);
  s.vx[a] = 2, s.vx[b] = -2;
  sim.step();
  const double gx = s.x[b] - s.x[a], gy = s.y[b] - s.y[a], gz = s.z[b] - s.z[a];
  const double ratio = std::sqrt(gx * gx + gy * gy + gz * gz) / m.dl;
  double p = 0;
  for (std::size_t i = 0; i < m.n; ++i) p += m.mass[i] * s.vx[i];
  const auto e = sim.energies();
  std::printf("compression_limit: the pair at %.6f of its length (0.2 without), momentum %.3e kg m/s, dissipated %.6e J (expected %.6e)\n",
              ratio, p, e.dissipated, 4 * m.mass[a]);
  EXPECT_NEAR(ratio, 0.5, 1e-9);
  EXPECT_NEAR(p, 0.0, 1e-15);
  EXPECT_NEAR(e.dissipated, 0.5 * (0.5 * m.mass[a]) * 16, 1e-9 * m.mass[a]);
  EXPECT_NEAR(s.vx[a], 0.0, 1e-12);  // the approach removed: both ends at the pair's mean velocity
  EXPECT_NEAR(s.vx[b], 0.0, 1e-12);
  // Gently loaded (no pair near half its length): the same bits with and without it.
  auto gentle = [&](const json& scene) {
    auto g = scene;
    g["time"]["end_s"] = 0.02;
    g["integrator"] = {{"type", "semi_implicit"}};
    g["materials"]["lung"] = test::material(780, 0.3, 960, 0.013);
    g["loads"] = json::array({{{"type", "surface_radial"}, {"traction_pa", 5}}});
    Simulation run(ps, test::scene(g));
    while (run.state().t < 0.02 - 1e-12) run.step();
    return run.state().x;
  };
  EXPECT_EQ(gentle(j), gentle(with));
}

namespace {
// The largest displacement of any particle after 20 steps from rest (m): 0 when F = I at rest.
double drift_from_rest(Simulation& sim) {
  for (int k = 0; k < 20; ++k) sim.step();
  double worst = 0;
  for (std::size_t i = 0; i < sim.model().n; ++i)
    worst = std::max({worst, std::fabs(sim.state().x[i] - sim.model().X[i]), std::fabs(sim.state().y[i] - sim.model().Y[i]),
                      std::fabs(sim.state().z[i] - sim.model().Z[i])});
  return worst;
}
}  // namespace

// tl_corrected on a real particle set's thin parts: a sheet one site thick standing out of a block
// (its far particles have neighbours in their own plane only, so their moment matrix is singular
// across it). The correction leaves that direction out (L the pseudo-inverse, F completed by the
// direction's projector) instead of falling back to L = I, whose F at rest was the moment matrix
// itself: the measured highest frequency stays within a few times the lattice's (Learn2Reg's raw
// set at 5 mm: 1.17e6 rad/s before, 1,695 after, 949 with the floor of ADiagonalRidge.., lattice 348),
// and the block at rest stays at rest.
TEST(TlCorrected, ASheetOneSiteThickKeepsTheTimeStep) {
  auto ps = test::block(6, 6, 6, 5.0);
  for (int i = 6; i < 12; ++i)  // out to 6 spacings from the block: its far half sees the sheet's plane only
    for (int j = 0; j < 6; ++j) ps.push(5.0 * i, 5.0 * j, 15.0, 1, 125.0, true);
  auto j = base(1e-3);
  j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0.1}};
  j["materials"]["lung"] = test::material(780, 0.46, 960, 0.013);
  Simulation sim(ps, test::scene(j));
  const auto& dt = sim.dt_info();
  std::printf("tl_corrected with a sheet: omega measured %.1f rad/s, lattice %.1f\n", dt.omega_measured, dt.omega_lattice);
  EXPECT_LT(dt.omega_measured, 6 * dt.omega_lattice);
  // At rest nothing moves: F = I at the reference state, sheet included.
  EXPECT_LT(drift_from_rest(sim), 1e-15);
}

// The same on a diagonal staircase ridge, where Learn2Reg's raw 7 mm set put its highest frequency
// once the sheets were mended: a ribbon one site wide and two tall whose steps go along the lattice's
// diagonal out of a block, so that its particles' neighbours are few and mostly diagonal (their
// moment matrix's least eigenvalue 0.1-0.2, below a lattice corner's 0.22-0.25, M = I inside). Such
// an eigenvalue is inverted as the floor 0.2 (TlCorrected::kFloor), F completed to I at rest: the
// measured frequency stays within 1.55 times the block's own (1.46; without the floor 1.86) and the
// ridge at rest stays at rest (along a floored direction F reads lambda / 0.2 of the strain). The
// block's own is 2.1 times the lattice estimate, which is an infinite lattice's: its corners and
// edges ring higher than its inside, so a particle set's frequency is measured against a block's.
TEST(TlCorrected, ADiagonalRidgeKeepsTheTimeStep) {
  auto ps = test::block(6, 6, 6, 5.0);
  for (int k = 0; k < 6; ++k)
    for (int dy = 0; dy < 2; ++dy)
      for (int z = 2; z < 4; ++z) ps.push(5.0 * (6 + k), 5.0 * (k + dy), 5.0 * z, 1, 125.0, true);
  // The first order, and tl_cell (its frequency printed; at rest it stays at rest too).
  for (const char* gradient : {"linear", "quadratic_cell"}) {
    auto j = base(1e-3);
    j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0.1}, {"gradient", gradient}};
    j["materials"]["lung"] = test::material(780, 0.46, 960, 0.013);
    Simulation sim(ps, test::scene(j));
    const auto& dt = sim.dt_info();
    const double block = Simulation(test::block(6, 6, 6, 5.0), test::scene(j)).dt_info().omega_measured;
    std::printf(
        "tl_corrected (%s) with a diagonal ridge: omega measured %.1f rad/s (mode largest at particle %zu), the block alone %.1f, "
        "lattice %.1f\n",
        gradient, dt.omega_measured, dt.omega_mode_at, block, dt.omega_lattice);
    if (std::string(gradient) == "linear") { EXPECT_LT(dt.omega_measured, 1.55 * block); }
    EXPECT_LT(drift_from_rest(sim), 1e-15) << gradient;
  }
}
// A patch cut from Learn2Reg's 7 mm set (the sites within 3 spacings of a particle at the lung's base,
// a tip under a sheet): four of its particles have a first-order eigenvalue below the floor and a
// quadratic fit of their own. tl_cell reads their F from the fit alone; when they also took the first
// order's completion, F was I + N at rest and the raw 7 mm lungs measured 3.95e6 rad/s (1,716 with it
// mended). At rest the patch stays at rest, in either gradient.
TEST(TlCorrected, ALungTipAtRestStaysAtRest) {
  ParticleSet ps;
  ps.spacing_mm = 5.0;
  const int sites[][3] = {{-1, -1, 0}, {-3, 0, 0},  {-2, 0, 0},  {-1, 0, 0}, {0, 0, 0},  {-2, -2, 1}, {-2, -1, 1}, {-1, -1, 1},
                          {0, -1, 1},  {-2, 0, 1},  {-1, 0, 1},  {0, 0, 1},  {1, 0, 1},  {2, 0, 1},   {-2, 1, 1},  {-1, 1, 1},
                          {0, 1, 1},   {-2, -1, 2}, {-1, -1, 2}, {0, -1, 2}, {1, -1, 2}, {-2, 0, 2},  {-1, 0, 2},  {0, 0, 2},
                          {1, 0, 2},   {2, 0, 2},   {-2, 1, 2},  {-1, 1, 2}, {0, 1, 2},  {1, 1, 2},   {0, 0, 3}};
  for (const auto& q : sites) ps.push(5.0 * q[0], 5.0 * q[1], 5.0 * q[2], 1, 125.0, true);
  for (const char* gradient : {"linear", "quadratic_cell"}) {
    auto j = base(1e-3);
    j["formulation"] = {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0.1}, {"gradient", gradient}};
    j["materials"]["lung"] = test::material(780, 0.46, 960, 0.013);
    Simulation sim(ps, test::scene(j));
    EXPECT_LT(drift_from_rest(sim), 1e-15) << gradient;
  }
}
