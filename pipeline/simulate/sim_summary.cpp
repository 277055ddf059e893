#include "pipeline/simulate/sim_summary.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "particles/units.hpp"
#include "solver/mps_song.hpp"
#include "solver/timestep.hpp"
#include "solver/loads/target_surface.hpp"
#include "segmentation/metrics.hpp"

namespace lungmps {

// What the target_surface loads hold at the end: null without them.
nlohmann::json target_summary(const solver::Simulation& sim) {
  const auto r = sim.target_residual();
  if (!r.particles) return nullptr;
  return {{"particles", r.particles},
          {"interface_particles", r.interface},
          {"pulled", r.acting},
          {"distance_to_go_mm", {{"mean", r.mean_mm}, {"p95", r.p95_mm}, {"max", r.max_mm}}}};
}

// Per scene material: its particles and the range of E and rho they carry (more than one value where
// the material takes its tissue from the CT: bands named material@k).
nlohmann::json material_summary(const solver::Model& m) {
  std::map<std::string, std::vector<std::size_t>> of;  // base name -> particles
  for (std::size_t i = 0; i < m.n; ++i) {
    const auto& name = m.materials[m.mat[i]].name;
    of[name.substr(0, name.find('@'))].push_back(i);
  }
  nlohmann::json out = nlohmann::json::object();
  for (auto& [name, idx] : of) {
    std::vector<double> E, rho;
    for (auto i : idx) {
      E.push_back(m.materials[m.mat[i]].youngs_modulus_pa);
      rho.push_back(m.materials[m.mat[i]].density_kg_m3);
    }
    std::sort(E.begin(), E.end());
    std::sort(rho.begin(), rho.end());
    auto q = [](const std::vector<double>& v, double p) { return v[std::min(v.size() - 1, std::size_t(p * double(v.size())))]; };
    out[name] = {
        {"particles", idx.size()},
        {"youngs_modulus_pa", {{"min", E.front()}, {"p05", q(E, 0.05)}, {"median", q(E, 0.5)}, {"p95", q(E, 0.95)}, {"max", E.back()}}},
        {"density_kg_m3", {{"min", rho.front()}, {"median", q(rho, 0.5)}, {"max", rho.back()}}}};
  }
  return out;
}

// One label's motion from its reference positions: mean and max displacement, SI motion at the
// apex and base (top and bottom tenth of its SI extent, top on the anatomy's superior side:
// ParticleSet::superior_z), centroids, and the best-fit affine map's determinant.
LabelMotion label_motion(const solver::Model& m, const solver::State& s, const std::vector<std::size_t>& idx, double sup) {
  LabelMotion r;
  double zmin = 1e300, zmax = -1e300;
  const double w = 1.0 / double(idx.size());
  for (auto i : idx) {
    zmin = std::min(zmin, sup * m.Z[i]);
    zmax = std::max(zmax, sup * m.Z[i]);
    const double u =
        std::sqrt((s.x[i] - m.X[i]) * (s.x[i] - m.X[i]) + (s.y[i] - m.Y[i]) * (s.y[i] - m.Y[i]) + (s.z[i] - m.Z[i]) * (s.z[i] - m.Z[i]));
    r.umean += u * w;
    r.umax = std::max(r.umax, u);
    const double X[3] = {m.X[i], m.Y[i], m.Z[i]}, x[3] = {s.x[i], s.y[i], s.z[i]};
    for (int a = 0; a < 3; ++a) {
      r.c0[a] += X[a] * w;
      r.c1[a] += x[a] * w;
    }
  }
  int na = 0, nb = 0;
  // Affine fit x - c1 = F (X - c0) by least squares: F = A B^-1 with A = sum x X^T, B = sum X X^T,
  // so det F = det A / det B.
  double A[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, B[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  for (auto i : idx) {
    const double uz = s.z[i] - m.Z[i];
    if (sup * m.Z[i] >= zmax - 0.1 * (zmax - zmin)) {
      r.apex += std::fabs(uz);
      ++na;
    }
    if (sup * m.Z[i] <= zmin + 0.1 * (zmax - zmin)) {
      r.base += std::fabs(uz);
      ++nb;
    }
    const double X[3] = {m.X[i] - r.c0[0], m.Y[i] - r.c0[1], m.Z[i] - r.c0[2]},
                 x[3] = {s.x[i] - r.c1[0], s.y[i] - r.c1[1], s.z[i] - r.c1[2]};
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 3; ++c) {
        A[3 * a + c] += x[a] * X[c];
        B[3 * a + c] += X[a] * X[c];
      }
  }
  if (na) r.apex /= na;
  if (nb) r.base /= nb;
  auto det3 = [](const double* M) {
    return M[0] * (M[4] * M[8] - M[5] * M[7]) - M[1] * (M[3] * M[8] - M[5] * M[6]) + M[2] * (M[3] * M[7] - M[4] * M[6]);
  };
  const double dB = det3(B);
  r.J = idx.size() >= 4 && dB != 0 ? det3(A) / dB : 1.0;
  return r;
}

// The particles of each label present (index lists, label order).
std::vector<std::pair<int, std::vector<std::size_t>>> particles_by_label(const ParticleSet& ps) {
  std::vector<std::pair<int, std::vector<std::size_t>>> out;
  std::vector<int> slot(256, -1);
  for (std::size_t i = 0; i < ps.size(); ++i) {
    auto& k = slot[ps.label[i]];
    if (k < 0) {
      k = int(out.size());
      out.push_back({int(ps.label[i]), {}});
    }
    out[std::size_t(k)].second.push_back(i);
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  return out;
}

// Per-label motion summary (label_motion), with the affine volume change and centroid shift.
nlohmann::json motion_summary(const solver::Simulation& sim, const ParticleSet& ps) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [l, idx] : particles_by_label(ps)) {
    const auto r = label_motion(sim.model(), sim.state(), idx, ps.superior_z);
    const double dc[3] = {units::si_to_mm(r.c1[0] - r.c0[0]), units::si_to_mm(r.c1[1] - r.c0[1]), units::si_to_mm(r.c1[2] - r.c0[2])};
    out[seg::label_key(std::uint8_t(l))] = {{"particles", idx.size()},
                                            {"mean_displacement_mm", units::si_to_mm(r.umean)},
                                            {"max_displacement_mm", units::si_to_mm(r.umax)},
                                            {"apex_si_displacement_mm", units::si_to_mm(r.apex)},
                                            {"base_si_displacement_mm", units::si_to_mm(r.base)},
                                            {"affine_volume_change", r.J - 1},
                                            {"centroid_shift_mm", {dc[0], dc[1], dc[2]}},
                                            {"centroid_shift_norm_mm", std::sqrt(dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2])}};
  }
  return out;
}

std::vector<double> phase_times(const solver::Profile& profile, std::size_t legs, double end_s) {
  std::vector<double> out;
  const int n = 20000;
  for (std::size_t k = 1; k <= legs; ++k) {
    const double want = double(k) / double(legs) - 1e-12;
    double t = std::nan("");
    for (int i = 0; i <= n; ++i) {
      double b = end_s * i / n;
      if (profile.factor(b) < want) continue;
      if (i == 0) {
        t = 0;
        break;
      }
      double a = end_s * (i - 1) / n;  // the crossing lies in (a, b]
      while (b - a > 1e-9) {
        const double c = 0.5 * (a + b);
        (profile.factor(c) >= want ? b : a) = c;
      }
      t = b;
      break;
    }
    out.push_back(t);
  }
  return out;
}

nlohmann::json target_phase_rows(const solver::SceneConfig& scene, const std::vector<std::string>& files,
                                 const std::function<bool(const std::string&)>& frame_exists,
                                 const std::function<void(const std::string&)>& warn) {
  const solver::TargetSurfaceSpec* tl = scene.loads_of<solver::TargetSurfaceSpec>().front();
  nlohmann::json phases = nlohmann::json::array();
  const auto times = phase_times(tl->profile, files.size(), scene.end_time_s);
  for (std::size_t ph = 0; ph < times.size(); ++ph) {
    const double t = times[ph];
    nlohmann::json row = {
        {"phase", ph + 1}, {"labels", files[ph]}, {"time_s", std::isnan(t) ? nlohmann::json(nullptr) : nlohmann::json(t)}};
    if (!std::isnan(t)) {
      const long f = std::lround(t / scene.frame_interval_s);
      char name[64];
      std::snprintf(name, sizeof name, "frames/frame_%06ld.vtu", f);
      if (std::fabs(double(f) * scene.frame_interval_s - t) < 1e-6 && frame_exists(name)) row["frame"] = name;
      else
        warn("target phase " + std::to_string(ph + 1) + " (" + files[ph] + ") is reached at t = " + std::to_string(t) +
             " s, between frames: set output.frame_interval_s to divide the phase interval");
    } else {
      warn("target phase " + std::to_string(ph + 1) + " (" + files[ph] + ") is not reached by time.end_s");
    }
    phases.push_back(row);
  }
  return phases;
}

nlohmann::json unbalanced_loads(const solver::Simulation& sim, const std::string& scene_file,
                                const std::function<void(const std::string&)>& warn) {
  nlohmann::json unbalanced = nlohmann::json::array();
  const bool held = std::any_of(sim.model().fixed_mask.begin(), sim.model().fixed_mask.end(), [](std::uint8_t m) { return m != 0; });
  for (std::size_t k = 0; k < sim.loads().size() && !held; ++k) {
    const auto& ld = *sim.loads()[k];
    const double ratio = ld.net_force_fraction();
    if (ratio > 0.05) {
      warn(scene_file + ": loads[" + std::to_string(k) + "] (" + ld.type() + ") is unbalanced: its net force is " +
           std::to_string(100 * ratio) + " % of its magnitude (open sides or a one-sided region) and no " +
           "constraint holds the body: it moves as a whole");
      unbalanced.push_back({{"load", k}, {"type", ld.type()}, {"net_fraction", ratio}});
    }
  }
  return unbalanced;
}

std::string setup_line(const solver::Simulation& sim) {
  const auto& dt = sim.dt_info();
  const auto at = solver::omega_mode_at_mm(sim.model(), dt);
  char mode_at[96];
  std::snprintf(mode_at, sizeof mode_at, "(%.1f, %.1f, %.1f) mm", at[0], at[1], at[2]);
  const auto dropped = sim.model().pairs_between_lungs_dropped;
  return sim.formulation().name() + ", " + sim.scene().integrator + ": " + std::to_string(sim.model().pairs.pairs()) + " pairs" +
         (dropped ? " (" + std::to_string(dropped) + " between the two lungs left out: separate bodies)" : std::string()) + "; omega_max " +
         std::to_string(dt.omega_max) + " rad/s (lattice " + std::to_string(dt.omega_lattice) + ", measured " +
         std::to_string(dt.omega_measured) + ", its mode largest at " + std::string(mode_at) +
         (dt.omega_loads > 0 ? "; the loads' springs included, alone up to " + std::to_string(dt.omega_loads) + " rad/s" : std::string()) +
         "), dt " + std::to_string(dt.dt_s) + " s set by " + dt.limited_by + (sim.viscosity_on() ? ", viscosity on" : ", no viscosity") +
         (sim.formulation().name() == "mps_song" ? "; pair kernels " + solver::pair_kernel_isa() : "");
}

}  // namespace lungmps
