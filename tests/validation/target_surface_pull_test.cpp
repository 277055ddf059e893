// The target_surface load's pull and its limits: a slab carried further than it is thick, the pull
// capped by what the neighbourhood carries, the strain relief, and a run the plain pull folds.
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
