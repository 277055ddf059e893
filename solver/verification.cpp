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

namespace lungmps::solver::verify {

using nlohmann::json;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

json pin(const std::string& comps, double x, double y, double z) {
  return {
      {"type", "fixed"}, {"components", comps}, {"box_min_mm", {x - 0.1, y - 0.1, z - 0.1}}, {"box_max_mm", {x + 0.1, y + 0.1, z + 0.1}}};
}

void fill(Run& r, const Simulation& sim, std::chrono::steady_clock::time_point t0) {
  r.particles = sim.model().n;
  r.steps = sim.state().step;
  r.dt_s = sim.dt_info().dt_s;
  r.wall_s = seconds_since(t0);
}

// The clamp of the plane through the origin with normal n (into the body): the layers behind it
// fixed, or ghosts mirroring the body (mirror_clamp).
json clamp(bool mirror, const std::array<double, 3>& n, double offset_mm = 0, bool variational = false) {
  json p = {n[0] * offset_mm, n[1] * offset_mm, n[2] * offset_mm};  // the plane n . x = offset (n one of +-e_a)
  if (mirror) return {{"type", "mirror_clamp"}, {"point_mm", p}, {"normal", n}, {"variational", variational}};
  json lo = {-1e3, -1e3, -1e3}, hi = {1e3, 1e3, 1e3};
  for (std::size_t a = 0; a < 3; ++a) {
    if (n[a] > 0) hi[a] = double(p[a]);
    if (n[a] < 0) lo[a] = double(p[a]) + 1e-6;
  }
  return {{"type", "fixed"}, {"box_min_mm", lo}, {"box_max_mm", hi}};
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

std::vector<FeSample> read_fe_reference(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open the finite-element reference (docs/calculix/static_cases.py writes it)");
  std::vector<FeSample> out;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    FeSample q{};
    if (!(ls >> q.x >> q.y >> q.z >> q.ux >> q.uy >> q.uz) || !std::isfinite(q.ux + q.uy + q.uz + q.x + q.y + q.z))
      throw InputError(path + ":" + std::to_string(line_no) + ": expected six numbers 'x y z ux uy uz' (mm)");
    out.push_back(q);
  }
  if (out.empty()) throw InputError(path + ": no samples");
  return out;
}

namespace {

// The particle set and scene of a static case (docs/calculix/static_cases.py has the same shapes).
std::pair<ParticleSet, json> static_case(const std::string& cs, const std::string& f, int across, bool mirror) {
  // A residual of 1e-5 of the load: the cantilever's errors agree with 1e-7's to 2e-5 (a third of the steps).
  const json relax = {{"type", "relax"}, {"tolerance", 1e-5}};
  const json lung = {{"labels", {1}}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.46}, {"density_kg_m3", 960}};
  json j = {{"schema_version", 1}, {"formulation", formulation(f)}, {"integrator", relax}, {"time", {{"end_s", 1}}}};
  if (cs == "fe_block") {
    const double dl = 25.0 / across;
    const int nxy = int(std::lround(50.0 / dl)), nclamp = 3;
    auto ps = lattice_block(nxy, nxy, across + nclamp, dl);
    for (auto& z : ps.z) z -= nclamp * dl;  // clamped over z < 0
    j["materials"] = {{"lung", lung}};
    j["constraints"] = json::array({clamp(mirror, {0, 0, 1})});
    j["loads"] = json::array({{{"type", "surface_traction"},
                               {"traction_pa", 0.5},
                               {"direction", {1, 0, 0}},
                               {"distribution", "area"},
                               {"box_min_mm", {-1e3, -1e3, 25.0 - dl}},
                               {"box_max_mm", {1e3, 1e3, 1e3}},
                               {"profile", "constant"}}});
    return {ps, j};
  }
  if (cs == "fe_sphere") {
    const double dl = 50.0 / across;
    auto ps = lattice_sphere(25.0 / dl, dl);
    j["materials"] = {{"lung", lung}};
    j["constraints"] = json::array({clamp(mirror, {0, 0, -1}, -12.5)});  // the cap z > 12.5 mm
    j["loads"] = json::array({{{"type", "surface_radial"}, {"traction_pa", 1.0}, {"direction", "normal"}, {"profile", "constant"}}});
    return {ps, j};
  }
  if (cs == "fe_cantilever") {
    const double dl = 20.0 / across;
    const int nl = int(std::lround(200.0 / dl)), nclamp = 3;
    auto ps = lattice_block(nl + nclamp, across, across, dl);
    for (auto& x : ps.x) x -= nclamp * dl;  // clamped over x < 0
    j["materials"] = {{"beam", {{"labels", {1}}, {"youngs_modulus_pa", 2e6}, {"poisson_ratio", 0.3975}, {"density_kg_m3", 1000}}}};
    j["constraints"] = json::array({clamp(mirror, {1, 0, 0})});
    j["loads"] = json::array({{{"type", "body_force"}, {"acceleration_m_s2", {0, -0.1, 0}}, {"profile", "constant"}}});
    return {ps, j};
  }
  throw UsageError("static case '" + cs + "' is not known (known: fe_block, fe_sphere, fe_cantilever)");
}

// u at p (mm): the linear moving least-squares fit u(X) = a + B (X - p) over the particles within
// h of p (Wendland C2 weights, reference positions; only label `label`'s unless it is -1), a.
Eigen::Vector3d mls_displacement(const Simulation& sim, const ParticleSet& ps, const Eigen::Vector3d& p, double h_mm, int label) {
  const auto& m = sim.model();
  const auto& s = sim.state();
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero();
  Eigen::Matrix<double, 4, 3> rhs = Eigen::Matrix<double, 4, 3>::Zero();
  for (std::size_t i = 0; i < m.n; ++i) {
    if (label >= 0 && ps.label[i] != label) continue;
    const Eigen::Vector3d d(units::si_to_mm(m.X[i]) - p.x(), units::si_to_mm(m.Y[i]) - p.y(), units::si_to_mm(m.Z[i]) - p.z());
    const double q = d.norm() / h_mm;
    if (q >= 1) continue;
    const double w = std::pow(1 - q, 4) * (1 + 4 * q);
    const Eigen::Vector4d b(1, d.x(), d.y(), d.z());
    const Eigen::RowVector3d u(units::si_to_mm(s.x[i] - m.X[i]), units::si_to_mm(s.y[i] - m.Y[i]), units::si_to_mm(s.z[i] - m.Z[i]));
    M += w * b * b.transpose();
    rhs += w * b * u;
  }
  return (M.fullPivLu().solve(rhs)).row(0).transpose();
}

// The rotation (rad) of the least-squares rigid motion t + w x (p - c) fitted to d at the points p.
double rigid_rotation(const std::vector<Eigen::Vector3d>& p, const std::vector<Eigen::Vector3d>& d) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& q : p) c += q / double(p.size());
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(3 * Eigen::Index(p.size()), 6);
  Eigen::VectorXd b(3 * Eigen::Index(p.size()));
  for (std::size_t k = 0; k < p.size(); ++k) {
    const Eigen::Vector3d r = p[k] - c;
    const auto row = 3 * Eigen::Index(k);
    A.block<3, 3>(row, 0).setIdentity();
    A.block<3, 3>(row, 3) << 0, r.z(), -r.y(), -r.z(), 0, r.x(), r.y(), -r.x(), 0;  // w x r = -[r]x w
    b.segment<3>(row) = d[k];
  }
  return A.colPivHouseholderQr().solve(b).tail<3>().norm();
}

// Relax `sim` to its tolerance and compare its answer with the reference's samples (r's common part;
// `sample_label`: the label whose particles the fit at each sample uses; null: all particles).
void relax_and_compare(Simulation& sim, const ParticleSet& ps, const std::vector<FeSample>& ref, std::chrono::steady_clock::time_point t0,
                       const std::vector<int>* sample_label, StaticFeResult& r) {
  while (!sim.relax_converged() && sim.state().step < 2000000) sim.step();
  fill(r, sim, t0);
  r.converged = sim.relax_converged();
  r.samples = ref.size();
  std::vector<Eigen::Vector3d> pts, diff, fe;
  double sum_d2 = 0, sum_f2 = 0, max_d = 0, max_f = 0, max_u = 0;
  for (std::size_t k = 0; k < ref.size(); ++k) {
    const FeSample& q = ref[k];
    const Eigen::Vector3d p(q.x, q.y, q.z), uf(q.ux, q.uy, q.uz);
    const Eigen::Vector3d u = mls_displacement(sim, ps, p, 2.5 * ps.spacing_mm, sample_label ? (*sample_label)[k] : -1);
    r.predicted.push_back({q.x, q.y, q.z, u.x(), u.y(), u.z()});
    pts.push_back(p);
    diff.push_back(u - uf);
    fe.push_back(uf);
    sum_d2 += (u - uf).squaredNorm();
    sum_f2 += uf.squaredNorm();
    max_d = std::max(max_d, (u - uf).norm());
    max_f = std::max(max_f, uf.norm());
    max_u = std::max(max_u, u.norm());
  }
  r.rms_error = std::sqrt(sum_d2 / sum_f2);
  r.max_error = max_d / max_f;
  r.peak_error = max_u / max_f - 1;
  r.rotation_mrad = 1e3 * rigid_rotation(pts, diff);
  r.fe_rotation_mrad = 1e3 * rigid_rotation(pts, fe);
}

}  // namespace

StaticFeResult static_fe(const std::string& cs, const std::string& f, int across, const std::vector<FeSample>& ref, bool mirror) {
  auto [ps, j] = static_case(cs, f, across, mirror);
  const auto t0 = std::chrono::steady_clock::now();
  Simulation sim(ps, read_scene(j, cs, "."));
  StaticFeResult r;
  relax_and_compare(sim, ps, ref, t0, nullptr, r);
  return r;
}

std::map<std::string, double> read_fe_values(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open the finite-element reference");
  std::map<std::string, double> out;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.rfind("#:", 0) != 0) continue;
    std::istringstream ls(line.substr(2));
    std::string key;
    double v = 0;
    if (!(ls >> key >> v) || !std::isfinite(v)) throw InputError(path + ":" + std::to_string(line_no) + ": expected '#: key number'");
    out[key] = v;
  }
  return out;
}

ParticleSet face_connected_body(const ParticleSet& in, std::size_t& dropped) {
  const LatticeSites sites(in);
  std::vector<long> comp(in.size(), -1);
  std::map<int, std::pair<std::size_t, long>> best;  // label: (size, component)
  for (std::size_t s0 = 0; s0 < in.size(); ++s0) {
    if (comp[s0] >= 0) continue;
    std::vector<std::size_t> stack{s0};
    comp[s0] = long(s0);
    std::size_t size = 0;
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      ++size;
      for (int a = 0; a < 3; ++a)
        for (long sgn : {-1L, 1L}) {
          auto s = sites.site(i);
          s[std::size_t(a)] += sgn;
          const std::size_t j = sites.at(s);
          if (j != LatticeSites::npos && in.label[j] == in.label[i] && comp[j] < 0) comp[j] = long(s0), stack.push_back(j);
        }
    }
    auto& b = best[in.label[s0]];
    if (size > b.first) b = {size, long(s0)};
  }
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < in.size(); ++i)
    if (comp[i] == best[in.label[i]].second) keep.push_back(i);
  dropped = in.size() - keep.size();
  return in.subset(keep);
}

LungTractionResult lung_traction(const ParticleSet& all, const std::string& f, const std::vector<FeSample>& ref, double traction_pa,
                                 double top_fraction, bool mirror) {
  std::size_t dropped = 0;
  const ParticleSet ps = face_connected_body(all, dropped);
  std::vector<int> labels;
  for (auto l : ps.label)
    if (std::find(labels.begin(), labels.end(), int(l)) == labels.end()) labels.push_back(int(l));
  json j = {{"schema_version", 1},
            {"formulation", formulation(f)},
            {"integrator", {{"type", "relax"}, {"tolerance", 1e-5}}},
            {"time", {{"end_s", 1}}},
            {"materials", {{"lung", {{"labels", labels}, {"youngs_modulus_pa", 780}, {"poisson_ratio", 0.46}, {"density_kg_m3", 960}}}}},
            {"constraints", json::array()},
            {"loads",
             json::array({{{"type", "surface_radial"}, {"traction_pa", traction_pa}, {"direction", "normal"}, {"profile", "constant"}}})}};
  // Each label's held band: what `fixed` with top_fraction holds.
  const RegionSelector select(ps);
  std::map<int, Region> bands;
  for (int l : labels) {
    bands[l].labels = {l};
    bands[l].top_fraction = top_fraction;
  }
  if (!mirror) {
    j["constraints"].push_back({{"type", "fixed"}, {"components", "xyz"}, {"top_fraction", top_fraction}});
  } else {
    // Each label's held band as a mirror clamp: the plane half a spacing below its lowest held
    // particle (a cell face of the lattice), normal towards the feet; the band's particles are the ghosts.
    for (int l : labels) {
      double low = 1e300;
      for (std::size_t i = 0; i < ps.size(); ++i)
        if (select.contains(bands[l], i)) low = std::min(low, ps.superior_z * ps.z[i]);
      const double plane = ps.superior_z * (low - 0.5 * ps.spacing_mm);
      j["constraints"].push_back({{"type", "mirror_clamp"},
                                  {"labels", {l}},
                                  {"point_mm", {0, 0, plane}},
                                  {"normal", {0, 0, -ps.superior_z}},
                                  {"unmirrored", "hold"}});
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  Simulation sim(ps, read_scene(j, "fe_lung", "."));
  // Each sample's label: its nearest particle's (the samples are cell centres, i.e. particles).
  std::vector<int> sample_label;
  for (const auto& q : ref) {
    std::size_t best = 0;
    double d2 = 1e300;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const double e = (ps.x[i] - q.x) * (ps.x[i] - q.x) + (ps.y[i] - q.y) * (ps.y[i] - q.y) + (ps.z[i] - q.z) * (ps.z[i] - q.z);
      if (e < d2) d2 = e, best = i;
    }
    sample_label.push_back(int(ps.label[best]));
  }
  LungTractionResult r;
  r.dropped = dropped;
  relax_and_compare(sim, ps, ref, t0, &sample_label, r);
  std::map<int, std::vector<Eigen::Vector3d>> pts, diff, fe;
  for (std::size_t k = 0; k < ref.size(); ++k) {
    const Eigen::Vector3d p(ref[k].x, ref[k].y, ref[k].z);
    const int l = sample_label[k];
    pts[l].push_back(p);
    fe[l].push_back(Eigen::Vector3d(ref[k].ux, ref[k].uy, ref[k].uz));
    diff[l].push_back(Eigen::Vector3d(r.predicted[k].ux, r.predicted[k].uy, r.predicted[k].uz) - fe[l].back());
  }
  for (const auto& [l, p] : pts) {
    r.label_rotation_mrad[l] = 1e3 * rigid_rotation(p, diff[l]);
    r.label_fe_rotation_mrad[l] = 1e3 * rigid_rotation(p, fe[l]);
  }
  // The load at full scale on the reference configuration (a dead load), its work and virial.
  const auto& m = sim.model();
  Forces load;
  load.resize(m.n, false);
  sim.add_external(sim.state(), sim.state().t, load);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < m.n; ++i) c += Eigen::Vector3d(m.X[i], m.Y[i], m.Z[i]) / double(m.n);
  std::map<int, Eigen::Vector3d> band_c;
  std::map<int, double> band_n;
  for (int l : labels) band_c[l] = Eigen::Vector3d::Zero(), band_n[l] = 0;
  for (std::size_t i = 0; i < m.n; ++i)
    if (select.contains(bands[int(ps.label[i])], i)) {
      band_c[int(ps.label[i])] += Eigen::Vector3d(m.X[i], m.Y[i], m.Z[i]);
      band_n[int(ps.label[i])] += 1;
    }
  const auto& s = sim.state();
  for (std::size_t i = 0; i < m.n; ++i) {
    if (!m.fixed_mask[i]) {
      const int l = int(ps.label[i]);
      auto& F = r.label_free_load_n[l];
      F[0] += load.fx[i], F[1] += load.fy[i], F[2] += load.fz[i];
      const Eigen::Vector3d mo =
          (Eigen::Vector3d(m.X[i], m.Y[i], m.Z[i]) - band_c[l] / band_n[l]).cross(Eigen::Vector3d(load.fx[i], load.fy[i], load.fz[i]));
      auto& M = r.label_free_moment_nm[l];
      M[0] += mo.x(), M[1] += mo.y(), M[2] += mo.z();
    }
    r.external_work_j += load.fx[i] * (s.x[i] - m.X[i]) + load.fy[i] * (s.y[i] - m.Y[i]) + load.fz[i] * (s.z[i] - m.Z[i]);
    r.load_virial_j += (load.fx[i] * (m.X[i] - c.x()) + load.fy[i] * (m.Y[i] - c.y()) + load.fz[i] * (m.Z[i] - c.z())) / 3;
    r.volume_m3 += m.volume[i];
  }
  return r;
}

}  // namespace lungmps::solver::verify
