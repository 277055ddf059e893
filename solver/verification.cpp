#include "solver/verification.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <unordered_map>
#include <vector>

#include "particles/error.hpp"
#include "particles/lattice_sites.hpp"
#include "particles/particle_set.hpp"
#include "particles/units.hpp"
#include "solver/region.hpp"
#include "solver/scene.hpp"
#include "solver/simulation.hpp"
#include "solver/verification_internal.hpp"

namespace lungmps::solver::verify {

using nlohmann::json;
using namespace detail;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

json pin(const std::string& comps, double x, double y, double z) {
  return {
      {"type", "fixed"}, {"components", comps}, {"box_min_mm", {x - 0.1, y - 0.1, z - 0.1}}, {"box_max_mm", {x + 0.1, y + 0.1, z + 0.1}}};
}

// A free oscillation started from rest shape with a mode's velocity: steps until the signal u()
// (0 at the start) first changes sign, up to 0.75 of r.reference_s; the period is twice that time
// (interpolated between steps), its error against r.reference_s, and the energy drift over it.
void half_period(Simulation& sim, const std::function<double()>& u, CantileverResult& r, std::chrono::steady_clock::time_point t0) {
  const auto e0 = sim.energies();
  double prev = u(), t_cross = 0;
  while (sim.state().t < 0.75 * r.reference_s) {
    sim.step();
    const double v = u();
    if (sim.state().step > 2 && prev * v < 0) {
      t_cross = sim.state().t - sim.dt_info().dt_s * v / (v - prev);
      break;
    }
    prev = v;
  }
  fill(r, sim, t0);
  r.period_s = 2 * t_cross;
  r.error = t_cross > 0 ? r.period_s / r.reference_s - 1 : std::nan("");
  const auto e1 = sim.energies();
  r.energy_drift = (e1.kinetic + e1.strain) / (e0.kinetic + e0.strain) - 1;
}

}  // namespace

namespace detail {

void fill(Run& r, const Simulation& sim, std::chrono::steady_clock::time_point t0) {
  r.particles = sim.model().n;
  r.steps = sim.state().step;
  r.dt_s = sim.dt_info().dt_s;
  r.wall_s = seconds_since(t0);
}

// The clamp of the plane through the origin with normal n (into the body): the layers behind it
// fixed, or ghosts mirroring the body (mirror_clamp).
json clamp(bool mirror, const std::array<double, 3>& n, double offset_mm, bool variational) {
  json p = {n[0] * offset_mm, n[1] * offset_mm, n[2] * offset_mm};  // the plane n . x = offset (n one of +-e_a)
  if (mirror) return {{"type", "mirror_clamp"}, {"point_mm", p}, {"normal", n}, {"variational", variational}};
  json lo = {-1e3, -1e3, -1e3}, hi = {1e3, 1e3, 1e3};
  for (std::size_t a = 0; a < 3; ++a) {
    if (n[a] > 0) hi[a] = double(p[a]);
    if (n[a] < 0) lo[a] = double(p[a]) + 1e-6;
  }
  return {{"type", "fixed"}, {"box_min_mm", lo}, {"box_max_mm", hi}};
}

}  // namespace detail

double mean_ux(const Simulation& sim, double xlo_mm, double xhi_mm) {
  const auto& m = sim.model();
  double u = 0;
  int c = 0;
  for (std::size_t i = 0; i < m.n; ++i)
    if (units::si_to_mm(m.X[i]) > xlo_mm && units::si_to_mm(m.X[i]) < xhi_mm) {
      u += sim.state().x[i] - m.X[i];
      ++c;
    }
  return c ? u / c : std::nan("");  // no particle in the slab: NaN, so that a caller's check fails
}

double kv_series(double t, double L, double M, double eta, double rho) {
  double sum = 0;
  for (int n = 1; n <= 400; ++n) {
    const double k = (2 * n - 1) * M_PI / (2 * L);
    const double b = eta * k * k / rho, c = M * k * k / rho, disc = b * b / 4 - c;
    double g;
    if (disc > 0) {  // g = A e^{r1 t} + B e^{r2 t}, A + B = 1, r1 A + r2 B = 0
      const double s = std::sqrt(disc), r1 = -b / 2 + s, r2 = -b / 2 - s;
      g = (-r2 * std::exp(r1 * t) + r1 * std::exp(r2 * t)) / (r1 - r2);
    } else {
      const double w = std::sqrt(-disc);
      g = std::exp(-b / 2 * t) * (std::cos(w * t) + b / (2 * w) * std::sin(w * t));
    }
    sum += 8.0 / ((2 * n - 1) * (2 * n - 1) * M_PI * M_PI) * g;
  }
  return 1 - sum;
}

json end_tractions(double sigma, double dl, int nx, bool consistent) {
  const double xend = nx * dl, depth = consistent ? 3 * dl : dl;
  json t = json::array();
  t.push_back({{"type", "surface_traction"},
               {"traction_pa", sigma},
               {"direction", {1, 0, 0}},
               {"box_min_mm", {xend - depth, -1e3, -1e3}},
               {"box_max_mm", {1e3, 1e3, 1e3}},
               {"profile", "constant"}});
  t.push_back({{"type", "surface_traction"},
               {"traction_pa", sigma},
               {"direction", {-1, 0, 0}},
               {"box_min_mm", {-1e3, -1e3, -1e3}},
               {"box_max_mm", {depth, 1e3, 1e3}},
               {"profile", "constant"}});
  return t;
}

json formulation(const std::string& name, double hourglass_alpha) {
  if (name == "tl_corrected") return {{"type", name}, {"stress_model", "svk"}, {"hourglass_alpha", hourglass_alpha}};
  if (name == "tl_linear") return {{"type", "tl_corrected"}, {"stress_model", "linear"}, {"hourglass_alpha", 0}};
  if (name == "tl_quadratic")
    return {{"type", "tl_corrected"}, {"stress_model", "svk"}, {"hourglass_alpha", hourglass_alpha}, {"gradient", "quadratic"}};
  if (name == "tl_cell")
    return {{"type", "tl_corrected"}, {"stress_model", "svk"}, {"hourglass_alpha", hourglass_alpha}, {"gradient", "quadratic_cell"}};
  return {{"type", name}};
}

BarResult uniaxial_bar(const std::string& f, int across) {
  const double E = 780, nu = 0.46, sigma = 0.78;  // 0.1 % strain: linear theory
  const double dl = 22.5 / across;
  int nx = int(std::lround(102.5 / dl));
  if (nx % 2 == 0) ++nx;  // a middle layer of particles
  const int ny = across, nz = across;
  const auto ps = lattice_block(nx, ny, nz, dl);
  const double xm = 0.5 * nx * dl, ym = 0.5 * ny * dl, zm = 0.5 * nz * dl;
  const double yo = (ny - 0.5) * dl, zo = (nz - 0.5) * dl;  // the outermost rows
  // Rigid modes only: a point of the middle section fully held, two more against rotations.
  const double yc = ny % 2 ? ym : ym - 0.5 * dl, zc = nz % 2 ? zm : zm - 0.5 * dl;
  json cons = json::array({pin("xyz", xm, yc, zc), pin("xy", xm, yc, zo), pin("x", xm, yo, zc)});
  const bool tl = f != "mps_song";
  json j = {{"schema_version", 1},
            {"formulation", formulation(f)},
            {"integrator", {{"type", "relax"}, {"tolerance", 1e-7}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"bar", {{"labels", {1}}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", 960}}}}},
            {"loads", end_tractions(sigma, dl, nx, tl)},
            {"constraints", cons}};
  const auto t0 = std::chrono::steady_clock::now();
  Simulation sim(ps, read_scene(j, "uniaxial bar", "."));
  while (!sim.relax_converged() && sim.state().step < 2000000) sim.step();
  BarResult r;
  fill(r, sim, t0);
  r.converged = sim.relax_converged();
  const auto& m = sim.model();
  const auto& s = sim.state();
  const double delta = mean_ux(sim, (nx - 1) * dl, 1e9) - mean_ux(sim, -1e9, dl);
  double ylo = 0, yhi = 0;
  int nl = 0, nh = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    if (std::fabs(units::si_to_mm(m.X[i]) - xm) > 0.1) continue;  // the middle cross-section
    if (units::si_to_mm(m.Y[i]) < dl) {
      ylo += s.y[i] - m.Y[i];
      ++nl;
    }
    if (units::si_to_mm(m.Y[i]) > (ny - 1) * dl) {
      yhi += s.y[i] - m.Y[i];
      ++nh;
    }
  }
  const double eps = sigma / E, L = units::mm_to_si((nx - 1) * dl), b = units::mm_to_si((ny - 1) * dl);
  r.axial_error = delta / (eps * L) - 1;
  r.lateral_error = (yhi / nh - ylo / nl) / (-nu * eps * b) - 1;
  return r;
}

CantileverResult cantilever(const std::string& f, int across, const std::string& integrator, bool mirror) {
  const double L = 0.2, H = 0.02, E = 2e6, nu = 0.3975, rho = 1000;
  const double dl = units::si_to_mm(H) / across;
  const int nl = int(std::lround(units::si_to_mm(L) / dl)), nclamp = 3;
  auto ps = lattice_block(nl + nclamp, across, across, dl);
  for (auto& x : ps.x) x -= nclamp * dl;  // clamped over x < 0
  json j = {{"schema_version", 1},
            {"formulation", formulation(f)},
            {"integrator", {{"type", integrator}, {"safety", 0.8}}},
            {"time", {{"end_s", 0.2}}},
            {"materials", {{"beam", {{"labels", {1}}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", rho}}}}},
            {"constraints", json::array({clamp(mirror, {1, 0, 0}, 0, true)})}};
  const auto t0 = std::chrono::steady_clock::now();
  Simulation sim(ps, read_scene(j, "cantilever", "."));
  auto& s = sim.state();
  const auto& m = sim.model();
  const double kL = 1.875, k = kL / L;
  const double M = std::sin(kL) + std::sinh(kL), N = std::cos(kL) + std::cosh(kL);
  const double Q = 2 * (std::cos(kL) * std::sinh(kL) - std::sin(kL) * std::cosh(kL));
  const double c0 = std::sqrt(E / (3 * (1 - 2 * nu)) / rho), Vf = 0.002;
  std::vector<std::size_t> tip;
  for (std::size_t i = 0; i < m.n; ++i) {
    const double x = m.X[i];
    if (x > 0) s.vy[i] = Vf * c0 * (M * (std::cos(k * x) - std::cosh(k * x)) - N * (std::sin(k * x) - std::sinh(k * x))) / Q;
    if (x > L - units::mm_to_si(dl)) tip.push_back(i);
  }
  auto tip_u = [&]() {
    double u = 0;
    for (auto i : tip) u += s.y[i] - m.Y[i];
    return u / double(tip.size());
  };
  CantileverResult r;
  r.reference_s = 2 * M_PI / (kL * kL * std::sqrt(E * H * H / 12 / (rho * L * L * L * L)));
  half_period(sim, tip_u, r, t0);
  return r;
}

CantileverResult free_bar(const std::string& f, int across) {
  const double L = 0.5, H = 0.05, E = 1e5, nu = 0.3, rho = 1000;
  const double dl = units::si_to_mm(H) / across;
  const int nl = int(std::lround(units::si_to_mm(L) / dl));
  const auto ps = lattice_block(nl, across, across, dl);
  // The first free-free mode (initial bending_mode), 1 mm/s at the ends: a small amplitude (linear theory).
  json j = {{"schema_version", 1},
            {"formulation", formulation(f)},
            {"integrator", {{"type", "symplectic_euler"}, {"dt_s", 1e-4}}},
            {"time", {{"end_s", 0.6}}},
            {"materials", {{"bar", {{"labels", {1}}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", rho}}}}},
            {"initial", json::array({{{"type", "bending_mode"},
                                      {"axis", "x"},
                                      {"direction", "y"},
                                      {"length_mm", units::si_to_mm(L)},
                                      {"end_velocity_m_s", 1e-3}}})}};
  const auto t0 = std::chrono::steady_clock::now();
  Simulation sim(ps, read_scene(j, "free bar", "."));
  auto& s = sim.state();
  const auto& m = sim.model();
  const double bL = 4.730040745, b = bL / L;
  std::vector<std::size_t> mid;
  for (std::size_t i = 0; i < m.n; ++i)
    if (std::fabs(m.X[i] - units::mm_to_si(0.5 * (nl - 1) * dl) - units::mm_to_si(0.5 * dl)) < units::mm_to_si(0.6 * dl)) mid.push_back(i);
  auto mid_u = [&]() {
    double u = 0;
    for (auto i : mid) u += s.y[i] - m.Y[i];
    return u / double(mid.size());
  };
  CantileverResult r;
  const double I = H * H * H * H / 12, A = H * H;
  r.reference_s = 2 * M_PI / (b * b * std::sqrt(E * I / (rho * A)));
  half_period(sim, mid_u, r, t0);
  return r;
}

}  // namespace lungmps::solver::verify
