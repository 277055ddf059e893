// The verification cases against finite-element references (solver/verification.hpp): the static
// bar, cantilever and lung-shape traction cases compared with CalculiX at the reference's samples
// (the displacement there by moving least squares), and the references' files.
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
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
#include "solver/verification.hpp"
#include "solver/verification_internal.hpp"

namespace lungmps::solver::verify {

using nlohmann::json;
using namespace detail;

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
