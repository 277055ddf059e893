// The registry's parts, each checked by its physics: initial states, the centroid path, the time
// step of a target's spring, fixed and mirror clamps, the compression limit, tl_corrected's sheets,
// ridges and a lung tip at rest.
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
