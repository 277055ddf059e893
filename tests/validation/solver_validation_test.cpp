// The analytic verification cases of docs/solver.md 7, with the tolerances.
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

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

namespace {

using verify::formulation;

void run_to_end(Simulation& sim, long max_steps = 10000000) {
  for (long k = 0; k < max_steps; ++k) {
    if (!sim.integrator().advances_time() ? sim.relax_converged() : sim.state().t >= sim.scene().end_time_s - 1e-12) break;
    sim.step();
  }
}

// The "period_s" line of a CalculiX reference in tests/validation/reference/ (0 when it has none).
double calculix_period(const std::string& name) {
  std::ifstream ref(test::source_dir() / "tests/validation/reference" / name);
  double T = 0;
  for (std::string line; std::getline(ref, line);)
    if (line.rfind("period_s ", 0) == 0) T = std::stod(line.substr(9));
  return T;
}

// A signed-distance field sampled on a 2 mm grid over [-60, 60] mm^3: f(x, y, z) in mm.
template <typename F>
Volume<float> field_mm(F f) {
  return test::sampled_field(61, 2.0, -60.0, f);
}

}  // namespace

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
    // The issue: 0.5 % / 2 % (tl_corrected), 5 % / 5 % (mps_song). mps_song's lateral contraction,
    // measured between the outermost particle rows of the middle section, is +10.5 % at 9
    // particles across (its free lateral faces are softer: n < n0 there, solver.md 7a) and falls with
    // resolution (lungmps-study --case bar); asserted at 12 % here so that a regression shows.
    EXPECT_LT(std::fabs(r.axial_error), f == "tl_corrected" ? 0.005 : 0.05);
    EXPECT_LT(std::fabs(r.lateral_error), f == "tl_corrected" ? 0.02 : 0.12);
  }
}

// (a) at a finer resolution: mps_song's surface softening falls like 1/N across (lateral error
// +21 %, +10.5 %, +6.9 %, +5.1 % at 5, 9, 13, 17 across: lungmps-study --case bar); at 21
// particles across both quantities are within the 5 %.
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
  // slightly: measured 1.95 % of u_s at t = tau, within the 2 %.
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

// target_surface: a sphere pulled to a concentric sphere 2 % larger reaches it (the pull is a
// penalty, so it lands short by about the tissue stress over the pull stiffness).
TEST(SolverValidation, TargetSurfacePullsASphereToALargerOne) {
  const double R = 8 * 5.0, grow = 0.02;  // mm
  const auto ps = test::sphere(8, 5.0);
  solver::TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm = {field_mm([&](double x, double y, double z) { return std::hypot(x, y, z) - R * (1 + grow); })};
  json j = {{"schema_version", 1},
            {"integrator", {{"type", "relax"}, {"tolerance", 1e-6}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"lung", test::material(780, 0.3, 960)}}},
            {"loads", json::array({{{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"profile", "constant"}}})}};
  Simulation sim(ps, test::scene(j), &t);
  run_to_end(sim, 50000);
  ASSERT_TRUE(sim.relax_converged());
  // The surface particles (on the lattice staircase, 35-40 mm out) land on the 40.8 mm sphere.
  const auto& m = sim.model();
  const double Rt = R * (1 + grow) * 1e-3;
  double before = 0, after = 0;
  int n = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!ps.surface[i]) continue;
    const double r0 = std::sqrt(m.X[i] * m.X[i] + m.Y[i] * m.Y[i] + m.Z[i] * m.Z[i]);
    const double r1 =
        std::sqrt(sim.state().x[i] * sim.state().x[i] + sim.state().y[i] * sim.state().y[i] + sim.state().z[i] * sim.state().z[i]);
    before += std::fabs(r0 - Rt) * 1e3;
    after += std::fabs(r1 - Rt) * 1e3;
    ++n;
  }
  std::printf("target surface: mean distance of the surface particles to the target %.3f mm before, %.3f mm after\n", before / n,
              after / n);
  EXPECT_LT(after / n, 0.5);
  EXPECT_LT(after, 0.15 * before);
}

// target_surface with a start field: the target moves from the start surface (a sphere of
// 42.5 mm, the particles' cell surface) to a sphere 2 mm larger as the profile goes from 0 to 1, and
// each surface particle keeps its depth: it ends 2 mm further out (within the penalty's shortfall),
// interior particles less.
TEST(SolverValidation, TargetSurfaceMorphMovesEachSurfaceParticleByTheSurfaceMotion) {
  const double R0 = 8 * 5.0 + 2.5, grow = 2.0;  // mm
  const auto ps = test::sphere(8, 5.0);
  solver::TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm = {field_mm([&](double x, double y, double z) { return std::hypot(x, y, z) - R0 - grow; })};
  t.start_sdf_mm = {field_mm([&](double x, double y, double z) { return std::hypot(x, y, z) - R0; })};
  json j = {{"schema_version", 1},
            {"integrator", {{"type", "semi_implicit"}}},
            {"time", {{"end_s", 1.5}}},
            {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}}},
            {"loads", json::array({{{"type", "target_surface"},
                                    {"stiffness_pa_per_mm", 1000},
                                    {"max_pull_mm", 0.3},
                                    {"profile", "smoothstep"},
                                    {"ramp_s", 0.6}}})}};
  Simulation sim(ps, test::scene(j), &t);
  run_to_end(sim);
  const auto& m = sim.model();
  double surf = 0, inner = 0;
  int ns = 0, ni = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    const double r0 = std::sqrt(m.X[i] * m.X[i] + m.Y[i] * m.Y[i] + m.Z[i] * m.Z[i]);
    const double r1 =
        std::sqrt(sim.state().x[i] * sim.state().x[i] + sim.state().y[i] * sim.state().y[i] + sim.state().z[i] * sim.state().z[i]);
    if (ps.surface[i]) {
      surf += (r1 - r0) * 1e3;
      ++ns;
    } else if (r0 < 0.02) {
      inner += (r1 - r0) * 1e3;
      ++ni;
    }
  }
  const auto res = sim.target_residual();
  std::printf("target morph: surface particles moved out %.3f mm (target %.1f), those within 20 mm %.3f mm; distance to go %.3f mm\n",
              surf / ns, grow, inner / ni, res.mean_mm);
  EXPECT_NEAR(surf / ns, grow, 0.15);
  EXPECT_GT(inner / ni, 0.0);
  EXPECT_LT(inner / ni, grow);
  // A penalty lands short by about the tissue stress over the stiffness (about 100 Pa / 1000 Pa/mm).
  EXPECT_LT(res.mean_mm, 0.2);
  EXPECT_EQ(res.acting, res.particles);
}

// target_surface through phases (a breathing cycle, TargetSurfaces::via_sdf_mm): a sphere's target
// goes from its own surface out by 2 mm (phase 1), out by 3 mm (phase 2), and back to the start
// (phase 3), each leg a third of a linear 1.5 s profile. At each phase's time the surface
// particles sit at that phase's radius (within the penalty's shortfall and the lag of a moving
// target), and at the end back where they began; without --start-labels a sequence is refused.
TEST(SolverValidation, TargetSurfaceThroughPhasesVisitsEachInOrder) {
  const double R0 = 8 * 5.0 + 2.5;  // mm
  const auto ps = test::sphere(8, 5.0);
  auto ball = [&](double dr) { return field_mm([=](double x, double y, double z) { return std::hypot(x, y, z) - R0 - dr; }); };
  solver::TargetSurfaces t;
  t.labels = {1};
  t.start_sdf_mm = {ball(0)};
  t.via_sdf_mm = {{ball(2.0)}, {ball(3.0)}};
  t.sdf_mm = {ball(0)};
  json j = {
      {"schema_version", 1},
      {"integrator", {{"type", "semi_implicit"}}},
      {"time", {{"end_s", 1.8}}},
      {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}}},
      {"loads",
       json::array(
           {{{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"max_pull_mm", 0.3}, {"profile", "linear"}, {"ramp_s", 1.5}}})}};
  Simulation sim(ps, test::scene(j), &t);
  auto surface_out = [&] {
    const auto& m = sim.model();
    double surf = 0;
    int ns = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      if (!ps.surface[i]) continue;
      const double r0 = std::sqrt(m.X[i] * m.X[i] + m.Y[i] * m.Y[i] + m.Z[i] * m.Z[i]);
      const auto& st = sim.state();
      surf += (std::sqrt(st.x[i] * st.x[i] + st.y[i] * st.y[i] + st.z[i] * st.z[i]) - r0) * 1e3;
      ++ns;
    }
    return surf / ns;
  };
  const double want[3] = {2.0, 3.0, 0.0};
  double got[3];
  for (int k = 0; k < 3; ++k) {
    while (sim.state().t < 0.5 * (k + 1) - 1e-9) sim.step();
    got[k] = surface_out();
  }
  std::printf("target through phases: surface out %.3f, %.3f, %.3f mm at the phases (targets 2, 3, 0 mm)\n", got[0], got[1], got[2]);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(got[k], want[k], 0.3) << "phase " << k + 1;
  run_to_end(sim);
  EXPECT_NEAR(surface_out(), 0.0, 0.15);
  solver::TargetSurfaces bad = t;
  bad.start_sdf_mm.clear();
  EXPECT_THROW(Simulation(ps, test::scene(j), &bad), UsageError);
}

// target_surface on a label embedded in another (a tumor in a lung): the inner ball's boundary
// particles (face neighbours of the outer label, inside the body) are pulled from their start
// surface to the same ball moved 3 mm along z, while the outer surface is held on its own start
// surface. The ball's boundary lands on the moved sphere, each particle at its start offset from it
// (within the penalty's shortfall); the outer particles next to the ball are not pulled (they lie
// deep inside their own label's surface). The pull is normal only, so the boundary may slide along
// the sphere: the ball's centroid follows by two thirds or more of the shift (equal stiffness).
TEST(SolverValidation, TargetSurfacePullsAnEmbeddedLabelByItsInterface) {
  const double R0 = 8 * 5.0 + 2.5, Rb = 15.0, shift = 3.0;  // mm
  auto ps = test::sphere(8, 5.0);
  std::size_t inner = 0, outer_surface = 0;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (std::sqrt(ps.x[i] * ps.x[i] + ps.y[i] * ps.y[i] + ps.z[i] * ps.z[i]) < Rb) {
      ps.label[i] = 4;
      ++inner;
    }
    outer_surface += ps.surface[i] != 0;
  }
  const auto outer = field_mm([&](double x, double y, double z) { return std::hypot(x, y, z) - R0; });
  solver::TargetSurfaces t;
  t.labels = {1, 4};
  t.sdf_mm = {outer, field_mm([&](double x, double y, double z) { return std::hypot(x, y, z - shift) - Rb; })};
  t.start_sdf_mm = {outer, field_mm([&](double x, double y, double z) { return std::hypot(x, y, z) - Rb; })};
  struct Result {
    solver::TargetResidual res;
    double c[3] = {0, 0, 0}, c_out = 0, shell = 0;
    std::size_t n_shell = 0;
  };
  // interface: the load's interface_stiffness_pa_per_mm (0: the surface's).
  auto run = [&](double interface) {
    json load = {{"type", "target_surface"}, {"stiffness_pa_per_mm", 5000}, {"max_pull_mm", 0}, {"profile", "smoothstep"}, {"ramp_s", 0.6}};
    if (interface > 0) load["interface_stiffness_pa_per_mm"] = interface;
    json j = {{"schema_version", 1},
              {"integrator", {{"type", "semi_implicit"}}},
              {"time", {{"end_s", 1.2}}},
              {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}, {"tumor", test::material(780, 0.3, 960, 0.013, {4})}}},
              {"loads", json::array({load})}};
    Simulation sim(ps, test::scene(j), &t);
    run_to_end(sim);
    Result r;
    r.res = sim.target_residual();
    const auto& m = sim.model();
    const auto& st = sim.state();
    const auto full = full_rows(m.pairs);
    for (std::size_t i = 0; i < m.n; ++i) {
      const double d[3] = {st.x[i] - m.X[i], st.y[i] - m.Y[i], st.z[i] - m.Z[i]};
      if (ps.label[i] == 4) {
        for (int a = 0; a < 3; ++a) r.c[a] += d[a] * 1e3 / double(inner);
        // A boundary particle (a face neighbour outside the ball): its distance to the moved sphere
        // against its start distance to the start sphere.
        bool boundary = false;
        for (auto q = full.start[i]; q < full.start[i + 1]; ++q) {
          const auto k = full.index[q];
          const double rr = std::hypot(m.X[k] - m.X[i], m.Y[k] - m.Y[i], m.Z[k] - m.Z[i]);
          boundary = boundary || (ps.label[k] != 4 && rr < 1.01 * m.dl);
        }
        if (!boundary) continue;
        const double X[3] = {m.X[i] * 1e3, m.Y[i] * 1e3, m.Z[i] * 1e3}, x[3] = {st.x[i] * 1e3, st.y[i] * 1e3, st.z[i] * 1e3 - shift};
        r.shell += std::fabs(std::hypot(x[0], x[1], x[2]) - std::hypot(X[0], X[1], X[2]));
        ++r.n_shell;
      } else if (ps.surface[i]) {
        r.c_out += d[2] * 1e3 / double(outer_surface);
      }
    }
    r.shell /= double(r.n_shell);
    std::printf(
        "embedded target (interface stiffness %.0f Pa/mm): %zu pulled, %zu of them on the ball's boundary (%zu ball particles, %zu on "
        "its boundary); boundary off its target %.3f mm; ball centroid moved (%.3f, %.3f, %.3f) mm (sphere moved 0, 0, %.1f); outer "
        "surface %.3f mm in z\n",
        interface > 0 ? interface : 5000.0, r.res.particles, r.res.interface, inner, r.n_shell, r.shell, r.c[0], r.c[1], r.c[2], shift,
        r.c_out);
    return r;
  };
  const auto r = run(0);
  // The outer surface and the ball's boundary shell (more than half of a 93-particle ball), not
  // the outer label's particles around the ball.
  EXPECT_EQ(r.res.particles - r.res.interface, outer_surface);
  EXPECT_EQ(r.res.interface, r.n_shell);
  EXPECT_LT(r.shell, 0.1);
  EXPECT_GT(r.c[2], 2.0 / 3.0 * shift);
  EXPECT_LT(r.c[2], shift);
  EXPECT_LT(std::fabs(r.c[0]) + std::fabs(r.c[1]), 0.05);
  EXPECT_LT(std::fabs(r.c_out), 0.2);
  // interface_stiffness_pa_per_mm a tenth of the surface's: the same particles pulled, the ball's
  // boundary a softer penalty (further off its target, the ball lagging its sphere more), the outer
  // surface held as before.
  const auto soft = run(500);
  EXPECT_EQ(soft.res.interface, r.res.interface);
  EXPECT_GT(soft.shell, 2 * r.shell);
  EXPECT_LT(soft.c[2], r.c[2]);
  EXPECT_LT(std::fabs(soft.c_out), 0.2);
}

// (b) Cantilever free oscillation: a 3-D square beam (L = 0.2 m, H = 0.02 m, 10 particles across)
// clamped at one end, started with the first-mode velocity profile; its first period against
// Euler-Bernoulli, T = 0.2770 s (solver.md 7b). The period is twice the time of the first zero crossing
// of the tip displacement.
// prescribed_displacement: an affine field u = A X on the surface of a sphere; the elastic solution
// under affine Dirichlet data is the same affine map everywhere (a uniform strain is in equilibrium),
// so the interior, free, ends at A X too; the surface particles sit exactly on their targets. Without
// a field the constraint is refused, naming the option that gives one.
TEST(SolverValidation, PrescribedAffineSurfaceDisplacementGivesTheAffineInterior) {
  const auto ps = test::sphere(7, 5.0);
  const double A[3][3] = {{0.02, 0.005, 0}, {0, -0.01, 0.004}, {0.003, 0, 0.015}};
  ImageGrid g;
  g.size = {41, 41, 41};
  g.spacing = {2.5, 2.5, 2.5};
  g.origin = {-50, -50, -50};
  VectorVolume u(g);
  for (std::size_t k = 0; k < 41; ++k)
    for (std::size_t j = 0; j < 41; ++j)
      for (std::size_t i = 0; i < 41; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        for (int a = 0; a < 3; ++a) u.at(i, j, k)[std::size_t(a)] = float(A[a][0] * p[0] + A[a][1] * p[1] + A[a][2] * p[2]);
      }
  json j = {{"schema_version", 1},
            {"integrator", {{"type", "relax"}, {"tolerance", 1e-7}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"lung", test::material(780, 0.3, 960)}}},
            {"constraints", json::array({{{"type", "prescribed_displacement"}, {"profile", "constant"}}})}};
  EXPECT_THROW(
      {
        try {
          Simulation bad(ps, test::scene(j));
        } catch (const UsageError& e) {
          EXPECT_NE(std::string(e.what()).find("--target-displacement"), std::string::npos) << e.what();
          throw;
        }
      },
      UsageError);
  Simulation sim(ps, test::scene(j), nullptr, &u);
  run_to_end(sim, 100000);
  ASSERT_TRUE(sim.relax_converged());
  const auto& m = sim.model();
  const auto& st = sim.state();
  double surf_err = 0, int_err = 0, int_motion = 0;
  std::size_t ns = 0, ni = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    const double X[3] = {m.X[i] * 1e3, m.Y[i] * 1e3, m.Z[i] * 1e3}, x[3] = {st.x[i] * 1e3, st.y[i] * 1e3, st.z[i] * 1e3};
    double e2 = 0, u2 = 0;
    for (int a = 0; a < 3; ++a) {
      const double ua = A[a][0] * X[0] + A[a][1] * X[1] + A[a][2] * X[2];
      e2 += std::pow(x[a] - X[a] - ua, 2);
      u2 += ua * ua;
    }
    if (ps.surface[i]) {
      surf_err = std::max(surf_err, std::sqrt(e2));
      ++ns;
    } else {
      int_err += std::sqrt(e2);
      int_motion += std::sqrt(u2);
      ++ni;
    }
  }
  std::printf("prescribed affine surface: %zu surface particles (max error %.2e mm), %zu interior: mean error %.4f mm of %.4f mm motion\n",
              ns, surf_err, ni, int_err / double(ni), int_motion / double(ni));
  EXPECT_EQ(sim.prescribed_particles(), ns);
  EXPECT_LT(surf_err, 1e-5);
  // mps_song: 4.9 % (its surface layer is softer than the bulk: issue 19); a regression shows above 7 %.
  EXPECT_LT(int_err / double(ni), 0.07 * int_motion / double(ni));
}

// A box's signed distance (mm): centre c, half extents h.
double box_sdf(double x, double y, double z, const double c[3], const double h[3]) {
  const double q[3] = {std::fabs(x - c[0]) - h[0], std::fabs(y - c[1]) - h[1], std::fabs(z - c[2]) - h[2]};
  const double out = std::sqrt(std::pow(std::max(q[0], 0.0), 2) + std::pow(std::max(q[1], 0.0), 2) + std::pow(std::max(q[2], 0.0), 2));
  return out + std::min(std::max({q[0], q[1], q[2]}), 0.0);
}

// The target surfaces of label 1: a box (centre c, half extents h, mm).
solver::TargetSurfaces box_target(std::array<double, 3> c, std::array<double, 3> h) {
  solver::TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm = {field_mm([&](double x, double y, double z) { return box_sdf(x, y, z, c.data(), h.data()); })};
  return t;
}

// target_surface morph "displacement": a slab 20 mm thick moves 30 mm along its normal, further
// than it is thick. The blend of the two distance fields has no inside half-way (at s = 0.5 it reads
// +5 mm between the two slabs), while the start surface carried by s u is the slab moved 15 mm: the
// slab is half-way at mid-ramp, and at the end 30 mm on, its thickness kept.
TEST(SolverValidation, TargetSurfaceCarriedByADisplacementMovesASlabFurtherThanItIsThick) {
  auto ps = test::block(4, 8, 8, 5.0);
  for (std::size_t i = 0; i < ps.size(); ++i) {
    ps.x[i] -= 30;
    ps.y[i] -= 20;
    ps.z[i] -= 20;
  }
  const double c0[3] = {-20, 0, 0}, c1[3] = {10, 0, 0}, h[3] = {10, 20, 20};
  solver::TargetSurfaces t;
  t.labels = {1};
  t.sdf_mm = {field_mm([&](double x, double y, double z) { return box_sdf(x, y, z, c1, h); })};
  t.start_sdf_mm = {field_mm([&](double x, double y, double z) { return box_sdf(x, y, z, c0, h); })};
  VectorVolume u(t.sdf_mm[0].grid);
  for (auto& v : u.data) v = {30.f, 0.f, 0.f};
  auto run = [&](const std::string& morph, double mid[2], double end[2]) {
    json j = {{"schema_version", 1},
              {"integrator", {{"type", "semi_implicit"}}},
              {"time", {{"end_s", 1.4}}},
              {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}}},
              {"loads", json::array({{{"type", "target_surface"},
                                      {"stiffness_pa_per_mm", 1000},
                                      {"max_pull_mm", 0.3},
                                      {"profile", "smoothstep"},
                                      {"ramp_s", 0.9},
                                      {"morph", morph}}})}};
    Simulation sim(ps, test::scene(j), &t, &u);
    auto measure = [&](double out[2]) {  // mean x displacement (mm), thickness along x (mm)
      const auto& m = sim.model();
      double ux = 0, lo = 1e300, hi = -1e300;
      for (std::size_t i = 0; i < m.n; ++i) {
        ux += (sim.state().x[i] - m.X[i]) * 1e3 / double(m.n);
        lo = std::min(lo, sim.state().x[i] * 1e3);
        hi = std::max(hi, sim.state().x[i] * 1e3);
      }
      out[0] = ux;
      out[1] = hi - lo;
    };
    while (sim.state().t < 0.45 - 1e-9) sim.step();
    measure(mid);
    run_to_end(sim);
    measure(end);
  };
  double mid[2], end[2];
  run("displacement", mid, end);
  std::printf(
      "slab moved 30 mm: carried by the displacement, %.2f mm at mid-ramp (thickness %.2f), %.2f mm at the end (thickness %.2f; start "
      "15)\n",
      mid[0], mid[1], end[0], end[1]);
  EXPECT_NEAR(mid[0], 15.0, 2.0);
  EXPECT_NEAR(end[0], 30.0, 1.0);
  EXPECT_NEAR(end[1], 15.0, 1.0);
  // The blend does not carry it half-way (its target has no inside there).
  double bmid[2], bend[2];
  try {
    run("blend", bmid, bend);
    std::printf("the blend: %.2f mm at mid-ramp (thickness %.2f), %.2f mm at the end (thickness %.2f)\n", bmid[0], bmid[1], bend[0],
                bend[1]);
    EXPECT_GT(std::fabs(bmid[1] - 15.0) + std::fabs(bmid[0] - 15.0), 2.0);
  } catch (const InputError& e) { std::printf("the blend stops: %s\n", e.what()); }
}

// target_surface support_exponent p: no particle is pulled harder than a flat face particle at
// saturation (k max_pull dl^2), and one with less support by (n_i / n_face)^p (n_i its reference
// number density, n_face the median over the surface). A block whose target lies 10 mm outside it
// (every pull saturated) starts from rest: after one symplectic Euler step each surface particle's
// momentum over dt is its pull, which is the uncapped pull or the cap, whichever is less; the
// corners are capped, a face's centre particle is not.
TEST(SolverValidation, TargetSurfacePullNeverExceedsWhatItsNeighbourhoodCarries) {
  const auto ps = test::block(5, 5, 5, 5.0);
  const auto t = box_target({12.5, 12.5, 12.5}, {22.5, 22.5, 22.5});
  const double dt = 1e-4, p = 2;
  auto pulls = [&](double exponent) {
    json j = {{"schema_version", 1},
              {"integrator", {{"type", "symplectic_euler"}, {"dt_s", dt}}},
              {"time", {{"end_s", 1}}},
              {"materials", {{"lung", test::material(780, 0.3, 960)}}},
              {"loads", json::array({{{"type", "target_surface"},
                                      {"stiffness_pa_per_mm", 1000},
                                      {"max_pull_mm", 0.3},
                                      {"support_exponent", exponent},
                                      {"profile", "constant"}}})}};
    Simulation sim(ps, test::scene(j), &t);
    sim.step();
    const auto& m = sim.model();
    std::vector<double> f(m.n, 0.0);
    for (std::size_t i = 0; i < m.n; ++i)
      f[i] = m.mass[i] / dt * std::sqrt(std::pow(sim.state().vx[i], 2) + std::pow(sim.state().vy[i], 2) + std::pow(sim.state().vz[i], 2));
    return std::make_pair(f, m);
  };
  const auto [f, m] = pulls(p);
  const auto [f0, m0] = pulls(0);
  const double face = 1e6 * 3e-4 * m.dl * m.dl;  // k max_pull dl^2 (N)
  std::vector<double> ndens(m.n, 0.0), nsurf;
  for (std::size_t i = 0; i < m.n; ++i) {
    for (std::size_t k = 0; k < m.n; ++k)
      if (k != i)
        ndens[i] += solver::mps_weight(
            std::sqrt(std::pow(m.X[k] - m.X[i], 2) + std::pow(m.Y[k] - m.Y[i], 2) + std::pow(m.Z[k] - m.Z[i], 2)), m.support);
    if (ps.surface[i]) nsurf.push_back(ndens[i]);
  }
  std::nth_element(nsurf.begin(), nsurf.begin() + long(nsurf.size() / 2), nsurf.end());
  const double n_face = nsurf[nsurf.size() / 2];
  double corner = 0, corner0 = 0, centre = 0, centre0 = 0;
  std::size_t capped = 0, surface = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!ps.surface[i]) continue;
    ++surface;
    const double cap = face * std::pow(std::min(1.0, ndens[i] / n_face), p);
    EXPECT_NEAR(f[i], std::min(f0[i], cap), 1e-9 * face) << "particle " << i;
    capped += cap < f0[i];
    const int on_faces = int(m.X[i] < 3e-3 || m.X[i] > 22e-3) + int(m.Y[i] < 3e-3 || m.Y[i] > 22e-3) + int(m.Z[i] < 3e-3 || m.Z[i] > 22e-3);
    const bool mid = std::fabs(m.Y[i] - 12.5e-3) < 1e-6 && std::fabs(m.Z[i] - 12.5e-3) < 1e-6 && m.X[i] < 3e-3;
    if (on_faces == 3) {
      corner = f[i];
      corner0 = f0[i];
    }
    if (mid) {
      centre = f[i];
      centre0 = f0[i];
    }
  }
  std::printf(
      "support cap: %zu of %zu surface particles capped; a corner %.3e N (%.3e uncapped), a face centre %.3e N (%.3e); face pull %.3e N\n",
      capped, surface, corner, corner0, centre, centre0, face);
  EXPECT_LT(corner, 0.5 * corner0);
  EXPECT_NEAR(centre, centre0, 1e-9 * face);
  EXPECT_GT(centre, 0.0);
}

// target_surface relief_ratio r_on: the pull on a particle is scaled by its neighbourhood's strain,
// a = min(1, (r_min - r_lo) / (r_on - r_lo), (r_hi - r_max) / (r_hi - 1 / r_on)) clamped to [0, 1],
// r_min / r_max its most compressed / stretched pair (current over reference length), r_lo / r_hi
// the stability limits. From a displaced state at rest, one symplectic Euler step gives each
// particle's pull as m / dt times its velocity less that of the same step without the load; with
// relief it is a times the plain pull, a computed here from the positions.
TEST(SolverValidation, TargetSurfaceReliefScalesThePullByTheNeighbourhoodsStrain) {
  const auto ps = test::block(5, 5, 5, 5.0);
  const auto t = box_target({12.5, 12.5, 12.5}, {22.5, 22.5, 22.5});
  const double dt = 1e-4, r_on = 0.8;
  auto velocities = [&](int load) {  // 0: no load, 1: the pull, 2: the pull with relief
    json j = {{"schema_version", 1},
              {"integrator", {{"type", "symplectic_euler"}, {"dt_s", dt}}},
              {"time", {{"end_s", 1}}},
              {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
    json ld = {{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"max_pull_mm", 0.3}, {"profile", "constant"}};
    if (load == 2) ld["relief_ratio"] = r_on;
    if (load) j["loads"] = json::array({ld});
    else j["loads"] = json::array({{{"type", "target_surface"}, {"stiffness_pa_per_mm", 1e-300}, {"profile", "constant"}}});
    Simulation sim(ps, test::scene(j), &t);
    // Particle 0 (a corner) pushed 60 % of the way to its x neighbour, particle 24 (another corner)
    // pulled 5 mm away from the block along -y: one pair compressed to 0.4, others stretched to 2.
    auto& st = sim.state();
    st.x[0] += 3e-3;
    st.y[24] += 5e-3;
    sim.step();
    std::vector<std::array<double, 3>> v(sim.model().n);
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = {sim.state().vx[i], sim.state().vy[i], sim.state().vz[i]};
    return std::make_pair(v, sim.model());
  };
  const auto [v0, m] = velocities(0);
  const auto v1 = velocities(1).first, v2 = velocities(2).first;
  std::vector<double> x(m.X), y(m.Y), z(m.Z);
  x[0] += 3e-3;
  y[24] += 5e-3;
  double a_min = 1;
  std::size_t relieved = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!ps.surface[i]) continue;
    double lo = 1e300, hi = 0;
    for (std::size_t k = 0; k < m.n; ++k) {
      const double r0 = std::sqrt(std::pow(m.X[k] - m.X[i], 2) + std::pow(m.Y[k] - m.Y[i], 2) + std::pow(m.Z[k] - m.Z[i], 2));
      if (k == i || r0 > m.support) continue;
      const double r = std::sqrt(std::pow(x[k] - x[i], 2) + std::pow(y[k] - y[i], 2) + std::pow(z[k] - z[i], 2)) / r0;
      lo = std::min(lo, r);
      hi = std::max(hi, r);
    }
    const double a = std::clamp(std::min({1.0, (lo - 0.2) / (r_on - 0.2), (3 - hi) / (3 - 1 / r_on)}), 0.0, 1.0);
    a_min = std::min(a_min, a);
    relieved += a < 1;
    for (int d = 0; d < 3; ++d) {
      const double pull = m.mass[i] / dt * (v1[i][std::size_t(d)] - v0[i][std::size_t(d)]);
      const double relief = m.mass[i] / dt * (v2[i][std::size_t(d)] - v0[i][std::size_t(d)]);
      EXPECT_NEAR(relief, a * pull, 1e-9 * (1 + std::fabs(pull))) << "particle " << i << " axis " << d;
    }
  }
  std::printf("relief: %zu surface particles relieved, smallest factor %.3f\n", relieved, a_min);
  EXPECT_GE(relieved, 4u);
  EXPECT_LT(a_min, 0.5);
}

// A 20 mm block whose target is a box 4 mm thick (a target that would crush it to a fifth): the plain
// pull folds a pair (the run stops, naming it); with relief_ratio 0.8 the pull lets go as the tissue
// compresses and the run reaches its end, every pair within the stability limits.
TEST(SolverValidation, TargetSurfaceReliefRunsWhereThePlainPullFolds) {
  const auto ps = test::block(5, 5, 5, 5.0);
  const auto t = box_target({10, 10, 10}, {2, 30, 30});
  auto make = [&](double relief) {
    json ld = {{"type", "target_surface"}, {"stiffness_pa_per_mm", 1000}, {"max_pull_mm", 0.3}, {"profile", "smoothstep"}, {"ramp_s", 0.9}};
    if (relief > 0) ld["relief_ratio"] = relief;
    json j = {{"schema_version", 1},
              {"integrator", {{"type", "semi_implicit"}}},
              {"time", {{"end_s", 1.3}}},
              {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}}},
              {"loads", json::array({ld})}};
    return std::make_unique<Simulation>(ps, test::scene(j), &t);
  };
  // A relief that starts below the stability limit could never act: refused, naming the key.
  try {
    make(0.1);
    ADD_FAILURE() << "relief_ratio 0.1 (below min_stretch 0.2) was accepted";
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("relief_ratio"), std::string::npos) << e.what(); }
  auto plain = make(0);
  std::string stop;
  try {
    while (plain->state().t < plain->scene().end_time_s - 1e-12) {
      plain->step();
      plain->check_state(true);
    }
  } catch (const NumericalError& e) { stop = e.what(); }
  std::printf("plain pull: %s\n", stop.empty() ? "ran to the end" : stop.c_str());
  EXPECT_NE(stop.find("compressed"), std::string::npos);
  auto relieved = make(0.8);
  while (relieved->state().t < relieved->scene().end_time_s - 1e-12) {
    relieved->step();
    relieved->check_state(true);
  }
  const auto& m = relieved->model();
  const auto& s = relieved->state();
  double lo = 1e300, thick_lo = 1e300, thick_hi = -1e300;
  for (std::size_t i = 0; i < m.n; ++i) {
    thick_lo = std::min(thick_lo, s.x[i]);
    thick_hi = std::max(thick_hi, s.x[i]);
    for (std::size_t k = 0; k < m.n; ++k) {
      const double r0 = std::sqrt(std::pow(m.X[k] - m.X[i], 2) + std::pow(m.Y[k] - m.Y[i], 2) + std::pow(m.Z[k] - m.Z[i], 2));
      if (k == i || r0 > m.support) continue;
      lo = std::min(lo, std::sqrt(std::pow(s.x[k] - s.x[i], 2) + std::pow(s.y[k] - s.y[i], 2) + std::pow(s.z[k] - s.z[i], 2)) / r0);
    }
  }
  std::printf("with relief 0.8: ran to t = %.2f s, most compressed pair %.3f, thickness %.1f mm (start 20, target 4)\n", s.t, lo,
              1e3 * (thick_hi - thick_lo));
  EXPECT_GT(lo, 0.2);
  EXPECT_LT(lo, 0.8);
  EXPECT_LT(1e3 * (thick_hi - thick_lo), 17.0);  // it was squeezed, not left alone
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

// Static cross-checks against CalculiX (issue 19): linear static answers with quadratic elements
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
