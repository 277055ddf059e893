// The analytic verification cases of docs/solver.md 7 (formulations, elasticity, viscosity, energy,
// the time step, the CalculiX references), each with its stated tolerance.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fstream>
#include <map>
#include <cstdio>

#include "particles/error.hpp"
#include "solver/simulation.hpp"
#include "solver/verification.hpp"
#include "solver_fixtures.hpp"
#include "test_env.hpp"
#include "validation_util.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

using namespace lungmps::test;

// (e) A rigid rotation gives no internal force; a non-objective strain would.
// The quadratic gradient correction (tl_corrected "gradient": "quadratic") reads the deformation
// gradient of a quadratic displacement exactly at every particle, the surface ones included (a
// one-sided neighbourhood): the strain energy of u = (a X Y, b Z^2, c X^2 + a Y Z) on a block equals
// sum_a V_a psi(F(X_a)) with the analytic F to 1e-9. The first-order correction is exact inside
// only: at the surface it reads the strain of its neighbourhood's centroid, about a spacing deeper
// (the soft surface layer of a bending beam), and misses the energy by more than 1 %.
TEST(SolverValidation, QuadraticGradientIsExactForAQuadraticFieldUpToTheSurface) {
  const auto ps = test::block(8, 7, 6, 5.0);
  const double a = 0.8, b = -0.6, c = 0.5;  // 1/m: strains up to about 3 %
  for (std::string f : {"tl_quadratic", "tl_corrected"}) {
    json j = {{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
    j["formulation"] = formulation(f, 0.0);
    j["formulation"]["stress_model"] = "svk";
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    double want = 0;
    const double E = 780, nu = 0.3, lam = E * nu / ((1 + nu) * (1 - 2 * nu)), mu = E / (2 * (1 + nu));
    for (std::size_t i = 0; i < m.n; ++i) {
      const double X = m.X[i], Y = m.Y[i], Z = m.Z[i];
      s.x[i] = X + a * X * Y;
      s.y[i] = Y + b * Z * Z;
      s.z[i] = Z + c * X * X + a * Y * Z;
      Eigen::Matrix3d F;
      F << 1 + a * Y, a * X, 0, 0, 1, 2 * b * Z, 2 * c * X, a * Z, 1 + a * Y;
      const Eigen::Matrix3d Eg = 0.5 * (F.transpose() * F - Eigen::Matrix3d::Identity());
      want += m.volume[i] * (0.5 * lam * Eg.trace() * Eg.trace() + mu * (Eg.array() * Eg.array()).sum());
    }
    const double got = sim.formulation().strain_energy(s);
    std::printf("quadratic field, %s: strain energy %.6e J, analytic %.6e J, relative error %.2e\n", f.c_str(), got, want, got / want - 1);
    if (f == "tl_quadratic") EXPECT_NEAR(got / want, 1.0, 1e-9);
    else EXPECT_GT(std::fabs(got / want - 1), 0.01);
  }
}

// "quadratic_cell" integrates each particle's cell with its strain's own gradient: for a small
// displacement whose strain varies linearly (u = a (X Y, Z^2, X^2 + Y Z), strains about 1e-4), the
// strain energy equals the exact integral of the linear-elastic energy over the block (each cell
// by 2 x 2 x 2 Gauss points, exact for it) to 0.1 %; nodal integration at the particles alone (the
// plain quadratic gradient) misses the cells' second moments: 0.5 % on this 8 x 7 x 6 block.
TEST(SolverValidation, CellQuadratureIntegratesALinearlyVaryingStrain) {
  const auto ps = test::block(8, 7, 6, 5.0);
  const double a = 2e-3, E = 780, nu = 0.3, lam = E * nu / ((1 + nu) * (1 - 2 * nu)), mu = E / (2 * (1 + nu));
  auto strain = [&](double X, double Y, double Z) {
    Eigen::Matrix3d G;  // grad u
    G << a * Y, a * X, 0, 0, 0, 2 * a * Z, 2 * a * X, a * Z, a * Y;
    return Eigen::Matrix3d(0.5 * (G + G.transpose()));
  };
  double exact = 0;
  const double dl = 5e-3, g = 0.5 / std::sqrt(3.0);
  for (std::size_t i = 0; i < ps.size(); ++i)
    for (int c = 0; c < 8; ++c) {
      const double X = (ps.x[i] + (c & 1 ? g : -g) * 5.0) * 1e-3, Y = (ps.y[i] + (c & 2 ? g : -g) * 5.0) * 1e-3,
                   Z = (ps.z[i] + (c & 4 ? g : -g) * 5.0) * 1e-3;
      const auto e = strain(X, Y, Z);
      exact += dl * dl * dl / 8 * (0.5 * lam * e.trace() * e.trace() + mu * (e.array() * e.array()).sum());
    }
  double err[2];
  int k = 0;
  for (std::string f : {"tl_cell", "tl_quadratic"}) {
    json j = {{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(E, nu, 960)}}}};
    j["formulation"] = formulation(f, 0.0);
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    for (std::size_t i = 0; i < m.n; ++i) {
      const double X = m.X[i], Y = m.Y[i], Z = m.Z[i];
      s.x[i] = X + a * X * Y;
      s.y[i] = Y + a * Z * Z;
      s.z[i] = Z + a * (X * X + Y * Z);
    }
    const double got = sim.formulation().strain_energy(s);
    err[k++] = got / exact - 1;
    std::printf("linearly varying strain, %s: strain energy %.6e J, exact integral %.6e J, relative error %+.2e\n", f.c_str(), got, exact,
                got / exact - 1);
  }
  EXPECT_LT(std::fabs(err[0]), 1e-3);
  EXPECT_LT(err[1], -3e-3);
  EXPECT_LT(std::fabs(err[0]), 0.1 * std::fabs(err[1]));
}

// MphElastic's free-free bar (solver/verification.hpp free_bar): the first bending period at 5
// particles across against the 3-D elastic answer, CalculiX (quadratic hexahedra, 80 x 8 x 8
// C3D20R, *FREQUENCY; tests/validation/reference/free_bar_calculix.txt, made by
// docs/calculix/free_bar.py): T = 0.50331 s, 3.47 % above Euler-Bernoulli (0.48642 s: L/H = 10 is
// not slender enough for it). tl_corrected with "quadratic_cell" lands within 1 %; mps_song's soft
// surface layer makes it 14 % long.
TEST(SolverValidation, FreeBarFirstPeriodAgainstCalculix) {
  const double T3d = calculix_period("free_bar_calculix.txt");
  ASSERT_GT(T3d, 0.4) << "tests/validation/reference/free_bar_calculix.txt: no period_s line";
  const auto c = verify::free_bar("tl_cell", 5);
  const auto m = verify::free_bar("mps_song", 5);
  std::printf(
      "free-free bar, 5 across: tl_cell T = %.5f s (%+.2f %% against CalculiX %.5f s, %+.2f %% against Euler-Bernoulli), "
      "mps_song %.5f s (%+.2f %%); %ld steps\n",
      c.period_s, 100 * (c.period_s / T3d - 1), T3d, 100 * c.error, m.period_s, 100 * (m.period_s / T3d - 1), c.steps);
  EXPECT_NEAR(c.period_s / T3d, 1.0, 0.01);
  EXPECT_GT(m.period_s / T3d, 1.1);
}

TEST(SolverValidation, RigidRotationGivesNoInternalForce) {
  const auto ps = test::block(6, 5, 4, 5.0);
  Eigen::Matrix3d Q = Eigen::AngleAxisd(30.0 * M_PI / 180, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  Eigen::Quaterniond qq(Q);
  for (std::string f : {"mps_song", "tl_corrected", "tl_linear", "tl_quadratic", "tl_cell"}) {
    json j = {{"schema_version", 1}, {"time", {{"end_s", 1}}}, {"materials", {{"lung", test::material(780, 0.46, 960)}}}};
    j["formulation"] = formulation(f, 0.1);
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    test::map_positions(s, m, Q);
    if (s.has_rotation()) {
      std::fill(s.qw.begin(), s.qw.end(), qq.w());
      std::fill(s.qx.begin(), s.qx.end(), qq.x());
      std::fill(s.qy.begin(), s.qy.end(), qq.y());
      std::fill(s.qz.begin(), s.qz.end(), qq.z());
    }
    Forces fo;
    fo.resize(m.n, s.has_rotation());
    sim.formulation().forces(s, fo);
    double fmax = 0;
    for (std::size_t i = 0; i < m.n; ++i) fmax = std::max(fmax, std::sqrt(fo.fx[i] * fo.fx[i] + fo.fy[i] * fo.fy[i] + fo.fz[i] * fo.fz[i]));
    const double scale = 780 * m.volume[0] / m.dl;  // E V / dl
    std::printf("rigid rotation %s: max |f| / (E V / dl) = %.3e\n", f.c_str(), fmax / scale);
    if (f == "tl_linear") EXPECT_GT(fmax / scale, 1e-3);  // small strain is not objective: the test sees it
    else EXPECT_LT(fmax / scale, 1e-10);
  }
}

// (c) Solid sphere under uniform outward traction: u = p r (1 - 2 nu) / E (Lame).
TEST(SolverValidation, LameSphereUnderRadialTraction) {
  const double E = 780, nu = 0.46, p = 1.0;
  for (std::string f : {"tl_corrected", "mps_song"}) {
    const auto ps = test::sphere(8, 5.0);
    json j = {{"schema_version", 1},
              {"formulation", formulation(f, 0.1)},
              {"integrator", {{"type", "relax"}, {"tolerance", 1e-7}}},
              {"time", {{"end_s", 1}}},
              {"materials", {{"lung", test::material(E, nu, 960)}}},
              {"loads", json::array({{{"type", "surface_radial"}, {"traction_pa", p}, {"profile", "constant"}}})}};
    Simulation sim(ps, test::scene(j));
    run_to_end(sim);
    ASSERT_TRUE(sim.relax_converged()) << f << " residual " << sim.residual();
    const auto& m = sim.model();
    const auto& s = sim.state();
    double sum = 0, worst = 0;
    int cnt = 0;
    const double expect = p * (1 - 2 * nu) / E;
    // The body is free: take out the rigid translation (rotation is tangential, so u_r ignores it).
    double t[3] = {0, 0, 0};
    for (std::size_t i = 0; i < m.n; ++i) {
      t[0] += (s.x[i] - m.X[i]) / double(m.n);
      t[1] += (s.y[i] - m.Y[i]) / double(m.n);
      t[2] += (s.z[i] - m.Z[i]) / double(m.n);
    }
    for (std::size_t i = 0; i < m.n; ++i) {
      const double R = std::sqrt(m.X[i] * m.X[i] + m.Y[i] * m.Y[i] + m.Z[i] * m.Z[i]);
      if (R < 1e-9 || R > 0.6 * 8 * m.dl) continue;  // interior
      const double ur = ((s.x[i] - m.X[i] - t[0]) * m.X[i] + (s.y[i] - m.Y[i] - t[1]) * m.Y[i] + (s.z[i] - m.Z[i] - t[2]) * m.Z[i]) / R;
      sum += ur / R;
      worst = std::max(worst, std::fabs(ur / R / expect - 1));
      ++cnt;
    }
    const double err = sum / cnt / expect - 1;
    std::printf("Lame sphere %s: interior mean u_r/r error %+.4f %%, pointwise max %.3f %%, %ld steps\n", f.c_str(), 100 * err, 100 * worst,
                sim.state().step);
    EXPECT_LT(std::fabs(err), f == "tl_corrected" ? 0.005 : 0.03) << f;
  }
}

using verify::end_tractions;
using verify::mean_ux;

// (a) Uniaxial bar, static: delta = sigma L / E, lateral contraction -nu eps b (9 particles across;
// lungmps-study --case bar runs it at other resolutions).
TEST(SolverValidation, UniaxialBarStatic) {
  for (std::string f : {"tl_corrected", "mps_song"}) {
    const auto r = verify::uniaxial_bar(f, 9);
    ASSERT_TRUE(r.converged) << f;
    std::printf("bar %s: axial error %+.3f %%, lateral error %+.3f %%, %ld steps\n", f.c_str(), 100 * r.axial_error, 100 * r.lateral_error,
                r.steps);
    // The tolerances: 0.5 % / 2 % (tl_corrected), 5 % / 5 % (mps_song). mps_song's lateral contraction,
    // measured between the outermost particle rows of the middle section, is +10.5 % at 9
    // particles across (its free lateral faces are softer: n < n0 there, solver.md 7a) and falls with
    // resolution (lungmps-study --case bar); asserted at 12 % here so that a regression shows.
    EXPECT_LT(std::fabs(r.axial_error), f == "tl_corrected" ? 0.005 : 0.05);
    EXPECT_LT(std::fabs(r.lateral_error), f == "tl_corrected" ? 0.02 : 0.12);
  }
}

// (a) at a finer resolution: mps_song's surface softening falls like 1/N across (lateral error
// +21 %, +10.5 %, +6.9 %, +5.1 % at 5, 9, 13, 17 across: lungmps-study --case bar); at 21
// particles across both quantities are within the stated 5 %.
TEST(SolverValidation, UniaxialBarMpsSongFine) {
  const auto r = verify::uniaxial_bar("mps_song", 21);
  ASSERT_TRUE(r.converged);
  std::printf("bar mps_song, 21 across: axial error %+.3f %%, lateral error %+.3f %%, %zu particles, %ld steps\n", 100 * r.axial_error,
              100 * r.lateral_error, r.particles, r.steps);
  EXPECT_LT(std::fabs(r.axial_error), 0.05);
  EXPECT_LT(std::fabs(r.lateral_error), 0.05);
}

using verify::kv_series;

// (d) Kelvin-Voigt creep, case A (overdamped): within 2 % of u_s at every output time. The bar of
// length 2L with opposite step tractions at both ends is, by symmetry, the bar fixed at x = 0.
TEST(SolverValidation, KelvinVoigtCreepCaseA) {
  const double E = 780, nu = 0.46, rho = 960, eta = 200, sigma = 1.0;
  const double dl = 0.5;  // mm: 20 particles along L = 10 mm
  const int nx = 41, ny = 9, nz = 9;
  const auto ps = test::block(nx, ny, nz, dl);
  const double xm = 20.5 * dl;
  const double M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu));
  const double tau = eta / M;
  json j = {
      {"schema_version", 1},
      {"formulation", {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0}}},
      {"integrator", {{"type", "semi_implicit"}}},
      {"time", {{"end_s", 5 * tau}}},
      {"materials", {{"lung", test::material(E, nu, rho, eta / rho)}}},
      {"loads", end_tractions(sigma, dl, nx, true)},
      {"constraints",
       json::array({{{"type", "fixed"}, {"components", "yz"}},
                    {{"type", "fixed"}, {"components", "x"}, {"box_min_mm", {xm - 0.1, -1, -1}}, {"box_max_mm", {xm + 0.1, 1e3, 1e3}}}})}};
  Simulation sim(ps, test::scene(j));
  const double L = 20 * dl * 1e-3, us = sigma * L / M;
  double worst = 0;
  for (double frac : {0.5, 1.0, 2.0, 3.0, 5.0}) {
    while (sim.state().t < frac * tau - 1e-12) sim.step();
    const double u = mean_ux(sim, (nx - 1) * dl, 1e9);
    const double ref = kv_series(sim.state().t, L, M, eta, rho);
    worst = std::max(worst, std::fabs(u / us - ref));
    std::printf("creep t/tau %.1f: u/u_s %.4f, series %.4f\n", sim.state().t / tau, u / us, ref);
  }
  // The MPS Laplacian of the viscous term is not first-order consistent at the free loaded ends (a
  // linear velocity field gives a small spurious force there), which slows the early creep
  // slightly: measured 1.95 % of u_s at t = tau, within the stated 2 %.
  EXPECT_LT(worst, 0.02);
}

// (f) Free vibration without viscosity: energy drift with the symplectic integrator.
TEST(SolverValidation, EnergyConservedWithoutViscosity) {
  for (std::string f : {"mps_song", "tl_corrected", "tl_penalty"}) {
    const auto ps = test::block(8, 8, 8, 5.0);
    json j = {{"schema_version", 1},
              {"formulation", f == "mps_song" ? formulation(f) : formulation("tl_corrected", f == "tl_penalty" ? 0.1 : 0.0)},
              {"integrator", {{"type", "velocity_verlet"}}},
              {"time", {{"end_s", 1}}},
              {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
    Simulation sim(ps, test::scene(j));
    auto& s = sim.state();
    const auto& m = sim.model();
    const double Lx = 8 * m.dl;
    for (std::size_t i = 0; i < m.n; ++i) {  // a smooth, non-rigid initial velocity
      s.vx[i] = 1e-4 * std::sin(M_PI * m.X[i] / Lx) * std::cos(M_PI * m.Y[i] / Lx);
      s.vy[i] = 1e-4 * std::cos(M_PI * m.Z[i] / Lx);
    }
    const double e0 = sim.energies().kinetic;
    // 4 periods of the slowest mode, estimated as the shear wave across the block twice.
    const double c_s = m.materials[0].c_s(), T = 2 * 2 * Lx / c_s;
    // Drift: the mean energy over the last period against the mean over the first (the bounded
    // oscillation of a symplectic integrator's energy is not drift); the largest excursion is printed.
    double first = 0, last = 0, excursion = 0;
    int nf = 0, nl = 0;
    while (s.t < 4 * T) {
      sim.step();
      const auto e = sim.energies();
      const double E = e.kinetic + e.strain;
      excursion = std::max(excursion, std::fabs(E - e0) / e0);
      if (s.t < T) {
        first += E;
        ++nf;
      }
      if (s.t > 3 * T) {
        last += E;
        ++nl;
      }
    }
    const double drift = std::fabs(last / nl - first / nf) / e0;
    std::printf("energy %s: drift %.2e, largest excursion %.2e, over %ld steps\n", f.c_str(), drift, excursion, s.step);
    EXPECT_LT(drift, f == "tl_penalty" ? 5e-3 : 1e-3) << f;
  }
}

TEST(SolverValidation, HandDtAboveTheLimitIsRefusedWithTheLimit) {
  const auto ps = test::block(4, 4, 4, 5.0);
  json j = {{"schema_version", 1},
            {"integrator", {{"type", "symplectic_euler"}, {"dt_s", 1.0}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"lung", test::material(780, 0.499, 960)}}}};
  try {
    Simulation sim(ps, test::scene(j));
    FAIL() << "accepted";
  } catch (const UsageError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("exceeds the elastic limit"), std::string::npos) << w;
    EXPECT_NE(w.find("nu 0.499"), std::string::npos) << w;
  }
}
// The cantilever clamped by mirror_clamp's variational ghosts instead of three fixed layers
// (docs/study.md): with tl_corrected's quadratic_cell the first period at 5 particles across is
// within 1 % of CalculiX's 3-D answer (0.27674 s; +0.25 % measured, +3.3 % with the fixed layers),
// and the ghosts' coupling conserves energy (drift over the half period below 1e-3).
TEST(SolverValidation, CantileverWithAMirrorClampAgainstCalculix) {
  const double T3d = calculix_period("cantilever_calculix.txt");
  ASSERT_GT(T3d, 0.2) << "tests/validation/reference/cantilever_calculix.txt: no period_s line";
  const auto r = verify::cantilever("tl_cell", 5, "symplectic_euler", true);
  std::printf("cantilever, tl_cell, 5 across, mirror clamp: T = %.5f s (%+.3f %% against CalculiX %.5f s), energy drift %.2e, %ld steps\n",
              r.period_s, 100 * (r.period_s / T3d - 1), T3d, r.energy_drift, r.steps);
  EXPECT_NEAR(r.period_s / T3d, 1.0, 0.01);
  EXPECT_LT(std::fabs(r.energy_drift), 1e-3);
}

TEST(SolverValidation, CantileverFirstPeriod) {
  const auto r = verify::cantilever("mps_song", 10);
  ASSERT_TRUE(std::isfinite(r.error)) << "no zero crossing";
  std::printf("cantilever (mps_song, H/dx = 10): T = %.4f s, Euler-Bernoulli %.4f s, error %+.2f %%, %ld steps\n", r.period_s,
              r.reference_s, 100 * r.error, r.steps);
  EXPECT_NEAR(r.period_s / r.reference_s, 1.0, 0.07);
}

// Static cross-checks against CalculiX: linear static answers with quadratic elements
// (docs/calculix/static_cases.py; the displacement at 189-336 sample nodes committed in
// tests/validation/reference/static_*_calculix.txt), each particle answer read at the same points
// (solver/verification.hpp static_fe). A clamped block under shear traction, a sphere inflated with
// its cap held, a cantilever under gravity. Asserted: each formulation's relative L2 error at the
// test's resolution (the figures of docs/study.md, with a margin), no rigid rotation in the error
// (the block's answer rotates 1.03 mrad, the rotation in its error is a sixth of it or less; the
// sphere's answer has none), the block and the sphere clamped by mirror_clamp's ghosts against
// fixed layers, and
// mps_song converging to CalculiX's answer at first order where it is cheap to refine.
TEST(SolverValidation, StaticAnswersAgainstCalculix) {
  std::map<std::string, std::vector<verify::FeSample>> refs;  // each reference read once
  auto ref = [&](const std::string& c) -> const std::vector<verify::FeSample>& {
    auto& r = refs[c];
    if (r.empty())
      r = verify::read_fe_reference((test::source_dir() / ("tests/validation/reference/static_" + c + "_calculix.txt")).string());
    return r;
  };
  struct Case {
    const char* name;
    const char* formulation;
    int across;
    double rms_below;
    bool mirror = false;
  };
  const Case cases[] = {
      {"fe_block", "mps_song", 5, 0.19},        {"fe_block", "tl_corrected", 5, 0.29},   {"fe_block", "tl_cell", 5, 0.32},
      {"fe_block", "mps_song", 10, 0.10},       {"fe_block", "mps_song", 5, 0.12, true}, {"fe_block", "tl_corrected", 5, 0.12, true},
      {"fe_block", "tl_cell", 5, 0.12, true},   {"fe_sphere", "mps_song", 10, 0.30},     {"fe_sphere", "tl_corrected", 10, 0.32},
      {"fe_sphere", "tl_cell", 10, 0.17},       {"fe_sphere", "mps_song", 14, 0.23},     {"fe_sphere", "mps_song", 10, 0.04, true},
      {"fe_sphere", "tl_cell", 10, 0.14, true}, {"fe_cantilever", "mps_song", 5, 0.34}};
  std::map<std::string, double> rms;
  for (const auto& c : cases) {
    const auto r = verify::static_fe(c.name, c.formulation, c.across, ref(std::string(c.name).substr(3)), c.mirror);
    ASSERT_TRUE(r.converged) << c.name << " " << c.formulation;
    std::printf(
        "%s %s, %d across%s (%zu particles, %ld steps): L2 error %.2f %%, max %.2f %%, peak %+.2f %%, rotation in the error %.4f "
        "mrad (CalculiX's answer %.4f mrad), %zu samples\n",
        c.name, c.formulation, c.across, c.mirror ? ", mirror clamp" : "", r.particles, r.steps, 100 * r.rms_error, 100 * r.max_error,
        100 * r.peak_error, r.rotation_mrad, r.fe_rotation_mrad, r.samples);
    EXPECT_LT(r.rms_error, c.rms_below) << c.name << " " << c.formulation << " " << c.across;
    // A rigid rotation in the error of the squat block or the sphere is spurious; the cantilever's is
    // its bending error (a beam too soft by 30 % rotates 30 % more), asserted by its L2 error.
    if (std::string(c.name) != "fe_cantilever") {
      EXPECT_LT(r.rotation_mrad, 0.2 * std::max(r.fe_rotation_mrad, 1.0)) << c.name << " " << c.formulation;
    }
    rms[std::string(c.name) + c.formulation + std::to_string(c.across) + (c.mirror ? "m" : "")] = r.rms_error;
  }
  // The mirror clamp takes out the fixed layers' soft root: the block's error falls by a third or more.
  for (std::string f : {"mps_song", "tl_corrected", "tl_cell"}) {
    EXPECT_LT(rms["fe_block" + f + "5m"], 0.7 * rms["fe_block" + f + "5"]) << f;
  }
  // The sphere's held cap likewise: mps_song 25.8 % -> 2.1 % at 10 across (its error was the cap's soft root).
  EXPECT_LT(rms["fe_spheremps_song10m"], 0.15 * rms["fe_spheremps_song10"]);
  // First order: the error falls at least like the spacing (5 -> 10 across halves it; 10 -> 14 by 10/14).
  EXPECT_LT(rms["fe_blockmps_song10"], 0.6 * rms["fe_blockmps_song5"]);
  EXPECT_LT(rms["fe_spheremps_song14"], 0.8 * rms["fe_spheremps_song10"]);
}

#include "stability_suite.hpp"

// Stiff and extreme cases, each with the outcome it must have: stable (a finite state, the Lame
// error reported), refused naming the limit, or stopped by the watch naming the step and what it
// saw (the pair compressed past its limit) before the state goes non-finite.
TEST(SolverValidation, StiffAndExtremeCases) {
  const auto cases = test::stability_suite();
  std::printf("%s", test::stability_table(cases).c_str());
  for (const auto& c : cases) {
    EXPECT_TRUE(c.finite) << c.name;  // stable or stopped: the watch stops a run before a NaN
    if (c.outcome == "refused") { EXPECT_NE(c.message.find("limit"), std::string::npos) << c.name << ": " << c.message; }
    if (c.outcome == "stopped") { EXPECT_NE(c.message.find("step"), std::string::npos) << c.name << ": " << c.message; }
    if (c.name.rfind("nu ", 0) == 0 || c.name.rfind("load x10", 0) == 0) {
      EXPECT_EQ(c.outcome, "stable") << c.name << ": " << c.message;
      EXPECT_LT(std::fabs(c.error), 0.01) << c.name;
    }
    if (c.name.rfind("dt 2", 0) == 0) { EXPECT_EQ(c.outcome, "refused") << c.name; }
    if (c.name.rfind("dt 0.5", 0) == 0 || c.name.rfind("dt 1.0", 0) == 0 || c.name.rfind("stiff core", 0) == 0 ||
        c.name.rfind("viscosity", 0) == 0) {
      EXPECT_EQ(c.outcome, "stable") << c.name << ": " << c.message;
    }
    if (c.name.rfind("50 % compression", 0) == 0) {
      EXPECT_EQ(c.outcome, "stopped") << c.name;
      EXPECT_NE(c.message.find("compressed"), std::string::npos) << c.message;
      EXPECT_GT(c.steps, 0) << c.name;
    }
    EXPECT_TRUE(c.outcome == "stable" || c.outcome == "refused" || c.outcome == "stopped") << c.name;
  }
}
