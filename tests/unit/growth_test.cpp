// Growth (solver/growth/): a prescribed stress-free stretch of the reference configuration, and the
// target surface carried by a global map (target_surface morph "affine").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "particles/error.hpp"
#include "particles/units.hpp"
#include "solver/mps_song.hpp"
#include "solver/simulation.hpp"
#include "tests/solver_fixtures.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using json = nlohmann::json;

namespace {

json base_scene(double end_s) {
  return {{"schema_version", 1},
          {"formulation", {{"type", "mps_song"}}},
          {"integrator", {{"type", "semi_implicit"}, {"safety", 0.8}}},
          {"time", {{"end_s", end_s}}},
          {"materials", {{"lung", test::material(780, 0.3, 960, 0.013)}, {"tumor", test::material(3000, 0.3, 960, 0.013, {4})}}},
          {"output", {{"frame_interval_s", end_s}, {"marker_interval_s", end_s}}}};
}

// Every neighbour pair's current over its grown reference length |U r0|, at the state's time.
std::pair<double, double> pair_ratio_range(const Simulation& sim) {
  const auto& m = sim.model();
  const auto& s = sim.state();
  double lo = 1e300, hi = 0;
  for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
    const double r = std::sqrt(std::pow(s.x[j] - s.x[i], 2) + std::pow(s.y[j] - s.y[i], 2) + std::pow(s.z[j] - s.z[i], 2));
    const double r0 = std::sqrt(std::pow(m.X[j] - m.X[i], 2) + std::pow(m.Y[j] - m.Y[i], 2) + std::pow(m.Z[j] - m.Z[i], 2));
    const double q = r / (r0 * m.pair_growth(i, j, s.t));
    lo = std::min(lo, q);
    hi = std::max(hi, q);
  });
  return {lo, hi};
}

}  // namespace

// A free block grown isotropically by a volume ratio of 1.331 (a linear stretch of 1.1) over 0.2 s
// takes the grown shape and carries no stress: at rest every pair is within 0.1 % of 1.1 times its
// reference length, the stored energy is a millionth of what the same stretch costs without the
// growth, and the growth's work (the integral of dU/dt at fixed positions) is what was dissipated.
TEST(Growth, AFreeBlockGrownIsotropicallyTakesItsGrownShapeStressFree) {
  auto ps = test::block(6, 6, 6, 5.0);
  auto j = base_scene(0.6);
  j["growth"] = json::array({{{"type", "isotropic"}, {"volume_ratio", 1.331}, {"profile", "smoothstep"}, {"ramp_s", 0.2}}});
  Simulation sim(ps, test::scene(j));
  while (sim.state().t < 0.6 - 1e-12) sim.step();
  const auto [lo, hi] = pair_ratio_range(sim);
  const auto e = sim.energies();
  // The same stretch without the growth: the block's positions scaled by 1.1 about its centroid.
  Simulation plain(ps, test::scene(base_scene(0.6)));
  State st = plain.state();
  test::map_positions(st, plain.model(), 1.1 * Eigen::Matrix3d::Identity());
  const double forced = plain.formulation().strain_energy(st);
  std::printf(
      "isotropic growth: pair ratios over 1.1 r0 %.5f..%.5f; strain %.3e J (the stretch ungrown %.3e J); growth work %.4e J, "
      "kinetic %.2e, dissipated %.4e J\n",
      lo, hi, e.strain, forced, e.growth_work, e.kinetic, e.dissipated);
  EXPECT_GT(lo, 0.999);
  EXPECT_LT(hi, 1.001);
  EXPECT_LT(e.strain, 1e-6 * forced);
  EXPECT_NEAR(e.growth_work, e.kinetic + e.strain + e.dissipated, 0.05 * std::fabs(e.growth_work));
  EXPECT_GT(e.growth_work, 0);
}

// With growth, mps_song's forces are the gradient of its stored energy and the growth's booked
// rate dU/df is the energy's derivative in the profile f, by central differences on a perturbed
// two-label sphere grown anisotropically (each label its own stretch, the interface pairs the mean),
// and every build of the pair kernels gives the same forces.
TEST(Growth, ForcesAndTheGrowthRateAreTheEnergysDerivatives) {
  auto ps = test::sphere(4, 5.0);
  for (std::size_t i = 0; i < ps.size(); i += 4) ps.label[i] = 4;
  TargetSurfaces t;  // the labels' global maps (no target fields: nothing pulls)
  t.labels = {1, 4};
  TargetSurfaces::Affine a1, a4;
  a1.A = {1.2, 0.05, 0, 0.05, 0.95, 0.02, 0, 0.02, 1.1};
  a4.A = {1.0, 0, 0.03, 0, 1.05, 0, 0.03, 0, 0.98};
  t.alignment = {a1, a4};
  auto j = base_scene(1.0);
  j["growth"] = json::array({{{"type", "aligned"}, {"profile", "linear"}, {"ramp_s", 1.0}}});
  Simulation sim(ps, test::scene(j), &t);
  State s = sim.state();
  s.t = 0.6;  // f = 0.6 of the linear profile
  std::uint64_t seed = 7;
  auto rnd = [&] {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    s.x[i] = 1.08 * s.x[i] + 3e-4 * rnd();
    s.y[i] = 1.02 * s.y[i] + 3e-4 * rnd();
    s.z[i] = 1.05 * s.z[i] + 3e-4 * rnd();
    const double q[4] = {1, 0.05 * rnd(), 0.05 * rnd(), 0.05 * rnd()};
    const double l = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    s.qw[i] = q[0] / l, s.qx[i] = q[1] / l, s.qy[i] = q[2] / l, s.qz[i] = q[3] / l;
  }
  auto& form = sim.formulation();
  std::vector<Forces> builds;
  for (const std::string isa : {"base", "avx2", "avx512"}) {
    try {
      set_pair_kernel_isa(isa);
    } catch (const UsageError&) { continue; }
    Forces f;
    f.resize(s.x.size(), true);
    form.forces(s, f);
    builds.push_back(f);
  }
  set_pair_kernel_isa("auto");
  ASSERT_FALSE(builds.empty());
  Forces f;
  f.resize(s.x.size(), true);
  form.forces(s, f);
  const double dudf = form.growth_dudf();
  double fmax = 0, worst_build = 0;
  for (std::size_t i = 0; i < s.x.size(); ++i) fmax = std::max(fmax, std::fabs(f.fx[i]) + std::fabs(f.fy[i]) + std::fabs(f.fz[i]));
  for (const auto& b : builds)
    for (std::size_t i = 0; i < s.x.size(); ++i)
      worst_build = std::max({worst_build, std::fabs(b.fx[i] - f.fx[i]), std::fabs(b.fy[i] - f.fy[i]), std::fabs(b.fz[i] - f.fz[i])});
  // -dU/dx by central differences at a few particles, each component.
  const double h = 1e-7;
  double worst = 0;
  for (std::size_t i = 0; i < s.x.size(); i += 37)
    for (int c = 0; c < 3; ++c) {
      auto& v = c == 0 ? s.x : c == 1 ? s.y : s.z;
      const double x0 = v[i];
      v[i] = x0 + h;
      const double up = form.strain_energy(s);
      v[i] = x0 - h;
      const double down = form.strain_energy(s);
      v[i] = x0;
      const double fd = -(up - down) / (2 * h);
      const double fa = c == 0 ? f.fx[i] : c == 1 ? f.fy[i] : f.fz[i];
      worst = std::max(worst, std::fabs(fd - fa));
    }
  // dU/df: the same state at f -+ 1e-4 (the time of the linear profile).
  const double df = 1e-4;
  State a = s, b = s;
  a.t = 0.6 + df;
  b.t = 0.6 - df;
  const double fd_dudf = (form.strain_energy(a) - form.strain_energy(b)) / (2 * df);
  std::printf("growth kernels: |F + dU/dx| at most %.2e of %.2e N; dU/df %.6e J against %.6e by differences; builds within %.2e N\n", worst,
              fmax, dudf, fd_dudf, worst_build);
  ASSERT_GT(fmax, 0);
  EXPECT_LT(worst, 1e-5 * fmax);
  EXPECT_NEAR(dudf, fd_dudf, 1e-5 * std::fabs(fd_dudf));
  EXPECT_GT(std::fabs(dudf), 0);
  EXPECT_LT(worst_build, 1e-11 * fmax);
}

// The solver's whole drive reproduces an exact affine motion: a sphere of radius 20 mm whose end
// surface is the start surface carried by a known map (scaled by 1.2 along z and 1.1 across,
// translated 12 mm), pulled by target_surface's morph "affine" with that map as its alignment and
// grown along its stretch ("aligned"), ends where the map puts every particle, within 0.25 mm (a
// twentieth of the spacing; the pull's own saturation and the voxel fields' interpolation), and
// without the growth the elastic solid, strained by the whole stretch, lags it.
TEST(Growth, TheAlignedDriveFollowsAnExactAffineMap) {
  auto ps = test::sphere(4, 5.0);  // radius 4 spacings: 20 mm
  const double sx = 1.1, sz = 1.2, tz = 12;
  TargetSurfaces t;
  t.labels = {1};
  auto start = [](double x, double y, double z) { return std::sqrt(x * x + y * y + z * z) - 21.5; };
  // The end surface: the start's level sets carried by y = diag(sx, sx, sz) x + (0, 0, tz), so that
  // each particle's own level (its depth) lies where the map puts it.
  auto end = [&](double x, double y, double z) {
    const double X = x / sx, Y = y / sx, Z = (z - tz) / sz;
    return std::sqrt(X * X + Y * Y + Z * Z) - 21.5;
  };
  t.start_sdf_mm.push_back(test::sampled_field(81, 1.0, -40.0, start));
  t.sdf_mm.push_back(test::sampled_field(81, 1.0, -40.0, end));
  TargetSurfaces::Affine a;
  a.A = {sx, 0, 0, 0, sx, 0, 0, 0, sz};
  a.t = {0, 0, tz};
  t.alignment = {a};
  auto run = [&](bool grow) {
    auto j = base_scene(1.2);
    j["formulation"]["spin_viscosity"] = true;
    j["loads"] = json::array({{{"type", "target_surface"},
                               {"stiffness_pa_per_mm", 3000},
                               {"max_pull_mm", 0.3},
                               {"morph", "affine"},
                               {"profile", "smoothstep"},
                               {"ramp_s", 0.8}}});
    if (grow) j["growth"] = json::array({{{"type", "aligned"}, {"profile", "smoothstep"}, {"ramp_s", 0.8}}});
    Simulation sim(ps, test::scene(j), &t);
    while (sim.state().t < 1.2 - 1e-12) sim.step();
    const auto& m = sim.model();
    const auto& s = sim.state();
    double mean = 0, worst = 0;
    for (std::size_t i = 0; i < m.n; ++i) {
      const double want[3] = {sx * m.X[i], sx * m.Y[i], sz * m.Z[i] + units::mm_to_si(tz)};
      const double e =
          units::si_to_mm(std::sqrt(std::pow(s.x[i] - want[0], 2) + std::pow(s.y[i] - want[1], 2) + std::pow(s.z[i] - want[2], 2)));
      mean += e;
      worst = std::max(worst, e);
    }
    return std::make_pair(mean / double(m.n), worst);
  };
  const auto grown = run(true), plain = run(false);
  std::printf("aligned drive on an exact affine map: mean %.3f mm, max %.3f mm off the map (without the growth %.3f / %.3f mm)\n",
              grown.first, grown.second, plain.first, plain.second);
  EXPECT_LT(grown.second, 0.25);
  EXPECT_GT(plain.first, 2 * grown.first);
}
