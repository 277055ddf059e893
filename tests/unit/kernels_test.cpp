// The solver's kernels and loops, apart from the scene: the pair loop, the SIMD pair kernels, the
// implicit viscosity solve, the fold forecast and the thread tuner.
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
#include "solver/simulation.hpp"
#include "solver/stability.hpp"
#include "solver_fixtures.hpp"

using namespace lungmps;
using namespace lungmps::solver;
using nlohmann::json;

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

// The three builds of the SIMD pair kernels (AVX-512, AVX2 + FMA, baseline x86-64; mps_song's and
// tl_corrected's, first order and with the cell's Hessian) give the same forces and torques to
// round-off on a deformed, rotated state; an unknown build name is refused with the known ones.
// Builds this CPU cannot run are skipped, and say so.
TEST(PairKernels, EveryBuildGivesTheSameForces) {
  const auto ps = test::sphere(5, 5.0);
  auto two = ps;
  for (std::size_t i = 0; i < two.size(); i += 3) two.label[i] = 4;  // two materials: the harmonic mean of mu
  const nlohmann::json forms[] = {{{"type", "mps_song"}},
                                  {{"type", "tl_corrected"}, {"hourglass_alpha", 0.1}},
                                  {{"type", "tl_corrected"}, {"hourglass_alpha", 0.1}, {"gradient", "quadratic_cell"}}};
  for (const auto& form : forms) {
    const auto scene =
        test::scene({{"schema_version", 1},
                     {"formulation", form},
                     {"time", {{"end_s", 0.01}}},
                     {"materials", {{"lung", test::material(780, 0.3, 960)}, {"tumor", test::material(7800, 0.45, 960, 0, {4})}}}});
    const bool rot = form["type"] == "mps_song";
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
      if (!rot) continue;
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
    if (rot) { ASSERT_GT(tmax, 0.0); }
    for (std::size_t k = 1; k < got.size(); ++k) {
      double df = 0, dt = 0;
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        df = std::max(
            {df, std::fabs(got[k].fx[i] - got[0].fx[i]), std::fabs(got[k].fy[i] - got[0].fy[i]), std::fabs(got[k].fz[i] - got[0].fz[i])});
        dt = std::max(
            {dt, std::fabs(got[k].tx[i] - got[0].tx[i]), std::fabs(got[k].ty[i] - got[0].ty[i]), std::fabs(got[k].tz[i] - got[0].tz[i])});
      }
      std::printf("pair kernels, %s: %s against base: max force difference %.2e of %.2e, torque %.2e of %.2e\n", form.dump().c_str(),
                  names[k].c_str(), df, fmax, dt, tmax);
      EXPECT_LT(df, 1e-11 * fmax);
      EXPECT_LE(dt, 1e-11 * tmax);
    }
  }
  try {
    solver::set_pair_kernel_isa("sse9");
    FAIL() << "an unknown build was accepted";
  } catch (const UsageError& e) { EXPECT_NE(std::string(e.what()).find("auto, avx512, avx2, base"), std::string::npos) << e.what(); }
}

// The viscosity CG's tolerance: 1e-3 by default for semi_implicit, written back with the effective
// parameters, range-checked, and not a key of the other integrators.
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

// The spins' viscosity: a rigid rotation (v = W x x, every spin W) is left as it is, surface
// particles included (their neighbourhoods are one-sided); spins that differ from it relax towards
// W, each by the same factor in every component, and the kinetic energy the call returns is the
// spins' loss.
TEST(Viscosity, SpinsRelaxTowardsTheNeighbourhoodsRigidRotation) {
  const auto ps = test::block(5, 5, 5, 5.0);
  std::vector<Material> mats(1);
  mats[0].viscosity_m2_s = 0.013;
  std::vector<int> of_label(256, -1);
  of_label[1] = 0;
  Model m = build_model(ps, 2.1, mats, of_label);
  Viscosity visc(m);
  State s;
  for (auto* v : {&s.x, &s.y, &s.z, &s.vx, &s.vy, &s.vz, &s.qw, &s.qx, &s.qy, &s.qz, &s.wx, &s.wy, &s.wz}) v->assign(m.n, 0.0);
  const double W[3] = {0.3, -0.2, 0.5};  // rad/s
  for (std::size_t i = 0; i < m.n; ++i) {
    s.x[i] = m.X[i], s.y[i] = m.Y[i], s.z[i] = m.Z[i], s.qw[i] = 1;
    s.vx[i] = W[1] * m.Z[i] - W[2] * m.Y[i];
    s.vy[i] = W[2] * m.X[i] - W[0] * m.Z[i];
    s.vz[i] = W[0] * m.Y[i] - W[1] * m.X[i];
    s.wx[i] = W[0], s.wy[i] = W[1], s.wz[i] = W[2];
  }
  const double dt = 1e-3;
  const double lost_rigid = visc.relax_spins(s, dt);
  double worst = 0;
  for (std::size_t i = 0; i < m.n; ++i)
    worst = std::max({worst, std::fabs(s.wx[i] - W[0]), std::fabs(s.wy[i] - W[1]), std::fabs(s.wz[i] - W[2])});
  EXPECT_LT(worst, 1e-12);
  EXPECT_LT(std::fabs(lost_rigid), 1e-18);
  // Spins off the rigid rotation by a pattern: each mismatch shrinks by one factor per particle.
  double ke0 = 0, ke1 = 0, fmin = 1, fmax = 0;
  std::vector<double> d0(3 * m.n);
  for (std::size_t i = 0; i < m.n; ++i) {
    const double d[3] = {0.1 * (1.5 + std::sin(double(i))), 0.1 * std::cos(double(i)), 0.05};
    s.wx[i] = W[0] + d[0], s.wy[i] = W[1] + d[1], s.wz[i] = W[2] + d[2];
    for (int c = 0; c < 3; ++c) d0[3 * i + std::size_t(c)] = d[c];
    ke0 += 0.5 * m.inertia_of(i) * (s.wx[i] * s.wx[i] + s.wy[i] * s.wy[i] + s.wz[i] * s.wz[i]);
  }
  const double lost = visc.relax_spins(s, dt);
  for (std::size_t i = 0; i < m.n; ++i) {
    const double d[3] = {s.wx[i] - W[0], s.wy[i] - W[1], s.wz[i] - W[2]};
    const double f = d[0] / d0[3 * i];
    EXPECT_NEAR(d[1], f * d0[3 * i + 1], 1e-12);
    EXPECT_NEAR(d[2], f * d0[3 * i + 2], 1e-12);
    fmin = std::min(fmin, f), fmax = std::max(fmax, f);
    ke1 += 0.5 * m.inertia_of(i) * (s.wx[i] * s.wx[i] + s.wy[i] * s.wy[i] + s.wz[i] * s.wz[i]);
  }
  std::printf("spin relaxation in 1 ms: mismatch kept %.4f-%.4f (interior to corner); energy %.6e J (spins' loss %.6e)\n", fmin, fmax, lost,
              ke0 - ke1);
  EXPECT_GT(fmin, 0.0);
  EXPECT_LT(fmax, 0.999);  // every particle's mismatch damped
  EXPECT_NEAR(lost, ke0 - ke1, 1e-12 * ke0);
  // Rate: g = sum_j c_ij |r0|^2 / (m dl^2); kappa 0.013 m^2/s at 5 mm is about 1e3 / s, so 1 ms damps by a good part.
  EXPECT_LT(fmin, 0.8);
}
