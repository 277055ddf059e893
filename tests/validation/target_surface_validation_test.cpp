// The target_surface load against its closed forms: a sphere pulled to a larger one, the morph, the
// phases in order, an embedded label's interface, and the affine interior of a prescribed surface.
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
  // mps_song: 4.9 % (its surface layer is softer than the bulk); a regression shows above 7 %.
  EXPECT_LT(int_err / double(ni), 0.07 * int_motion / double(ni));
}

// prescribed_displacement with "components": "normal" (sliding along a moving wall): a uniform field
// u = (0, 0, 2 mm) on a sphere's surface. Each surface particle is moved only along its outward
// normal n, (x - X) . n = u . n, and slides freely along the wall. The equilibrium is the rigid
// translation (no strain, every normal component at its value): every particle ends 2 mm up, though
// the field is imposed on none along its tangent (at the equator, where n . u = 0, the wall only
// holds the particle from moving sideways).
TEST(SolverValidation, PrescribedNormalComponentsSlideTheSurfaceAlongItsWall) {
  auto ps = test::sphere(7, 5.0);
  for (std::size_t i = 0; i < ps.size(); ++i) {  // the sphere's outward normals, as voxelize gives a surface's
    if (!ps.surface[i]) continue;
    const auto p = ps.position(i);
    const double r = std::hypot(p[0], p[1], p[2]);
    ps.nx[i] = float(p[0] / r), ps.ny[i] = float(p[1] / r), ps.nz[i] = float(p[2] / r);
  }
  ImageGrid g;
  g.size = {41, 41, 41};
  g.spacing = {2.5, 2.5, 2.5};
  g.origin = {-50, -50, -50};
  VectorVolume u(g, {0.f, 0.f, 2.f});
  json j = {{"schema_version", 1},
            {"integrator", {{"type", "relax"}, {"tolerance", 1e-7}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"lung", test::material(780, 0.3, 960)}}},
            {"constraints", json::array({{{"type", "prescribed_displacement"}, {"components", "normal"}, {"profile", "constant"}}})}};
  Simulation sim(ps, test::scene(j), nullptr, &u);
  run_to_end(sim, 100000);
  ASSERT_TRUE(sim.relax_converged());
  const auto& m = sim.model();
  const auto& st = sim.state();
  double normal_err = 0, worst = 0, equator = 0;
  std::size_t surface = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    const double d[3] = {(st.x[i] - m.X[i]) * 1e3, (st.y[i] - m.Y[i]) * 1e3, (st.z[i] - m.Z[i]) * 1e3};
    worst = std::max({worst, std::fabs(d[0]), std::fabs(d[1]), std::fabs(d[2] - 2.0)});
    if (!ps.surface[i]) continue;
    ++surface;
    EXPECT_EQ(m.fixed_mask[i], 0);  // free for the integrator: the constraint sets the normal part only
    normal_err = std::max(normal_err, std::fabs(d[0] * ps.nx[i] + d[1] * ps.ny[i] + (d[2] - 2.0) * ps.nz[i]));
    if (std::fabs(ps.nz[i]) < 0.2) equator = std::max(equator, std::fabs(d[2] - 2.0));
  }
  std::printf(
      "sliding surface: %zu particles on their wall within %.2e mm; every particle within %.5f mm of the 2 mm translation "
      "(the equator's, free along z: %.5f mm)\n",
      surface, normal_err, worst, equator);
  EXPECT_EQ(surface, sim.prescribed_particles());
  EXPECT_LT(normal_err, 1e-6);
  EXPECT_LT(worst, 0.02);  // 1 % of the motion
}
