#include "pipeline/simulate/run_driver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "particles/error.hpp"
#include "particles/stop.hpp"
#include "particles/units.hpp"
#include "solver/mps_song.hpp"
#include "pipeline/simulate/sim_summary.hpp"
#include "segmentation/metrics.hpp"
#include "solver/loads/target_surface.hpp"
#include "solver/stability.hpp"

namespace lungmps {

std::string pvd(const std::vector<double>& times) {
  std::ostringstream s;
  s.precision(10);
  s << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n";
  for (std::size_t k = 0; k < times.size(); ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "frames/frame_%06zu.vtu", k);
    s << "    <DataSet timestep=\"" << times[k] << "\" group=\"\" part=\"0\" file=\"" << name << "\"/>\n";
  }
  s << "  </Collection>\n</VTKFile>\n";
  return s.str();
}

Vec3d marker_position_mm(const solver::Simulation& sim, const Marker& mk) {
  Vec3d p{0, 0, 0};
  for (std::size_t k = 0; k < mk.particles.size(); ++k) {
    const auto i = mk.particles[k];
    p[0] += mk.weights[k] * units::si_to_mm(sim.state().x[i]);
    p[1] += mk.weights[k] * units::si_to_mm(sim.state().y[i]);
    p[2] += mk.weights[k] * units::si_to_mm(sim.state().z[i]);
  }
  return p;
}

RunDriver::RunDriver(solver::Simulation& sim, const ParticleSet& ps, RunRecord& rec, RunHooks hooks)
    : sim_(sim), ps_(ps), rec_(rec), hooks_(std::move(hooks)), by_label_(particles_by_label(ps)) {
  // Every label's trajectory: centroid, its displacement, the volume of the best-fit affine map
  // (reference particle volume x det F) and the largest displacement.
  for (const auto& [l, idx] : by_label_) {
    double v = 0;
    for (auto i : idx) v += ps.volume_mm3[i] / 1000.0;
    ref_ml_.push_back(v);
  }
}

// The pair watch at every frame: the most compressed and stretched pairs, and a forecast of when
// each would reach its stability limit at the rate since the last frame (one warning each, with
// where and the remedy, long before the step that would stop the run).
void RunDriver::watch_pairs() {
  const auto& sc = sim_.scene();
  const auto& ex = sim_.pair_extremes();
  worst_min_ = std::min(worst_min_, ex.min_ratio);
  worst_max_ = std::max(worst_max_, ex.max_ratio);
  auto at = [&](std::size_t i) {
    char b[80];
    std::snprintf(b, sizeof b, "(%.1f, %.1f, %.1f) mm", ps_.x[i], ps_.y[i], ps_.z[i]);
    return std::string(b);
  };
  hooks_.debug("pairs at t " + std::to_string(ex.t) + " s: most compressed " + std::to_string(ex.min_ratio) + " at " + at(ex.min_i) +
               ", most stretched " + std::to_string(ex.max_ratio) + " at " + at(ex.max_i));
  if (prev_.t >= 0 && ex.t > prev_.t) {
    bool target = false, relieved = false;
    for (const auto* l : sc.loads_of<solver::TargetSurfaceSpec>()) {
      target = true;
      relieved = relieved || l->relief_ratio > 0;
    }
    double floor = 0;  // a compression_limit keeps the pairs above its ratio
    for (const auto& c : sc.constraints) floor = std::max(floor, c->compression_floor());
    const std::string remedy =
        !target    ? "a smaller load, a softer profile or a coarser spacing"
        : relieved ? std::string(floor > 0 ? "" : "a compression_limit constraint (pipeline/scenes/surface_driven.json), ") +
                         "a coarser spacing, support_exponent 2 in the target_surface load "
                         "(pipeline/scenes/surface_driven_capped.json) or a smaller max_pull_mm"
                   : "relief_ratio 0.8 in the target_surface load, a coarser spacing, or a smaller max_pull_mm";
    for (int side = 0; side < 2; ++side) {
      bool& warned = side ? warned_max_ : warned_min_;
      if (warned) continue;
      const double r0 = side ? prev_.max_ratio : prev_.min_ratio, r1 = side ? ex.max_ratio : ex.min_ratio;
      const double limit = side ? sc.max_stretch : sc.min_stretch;
      if (!side && floor > limit) continue;  // held above the limit
      const auto f = solver::forecast_fold(prev_.t, r0, ex.t, r1, limit, sc.end_time_s);
      if (!f.warn) continue;
      warned = true;
      hooks_.warn("t " + std::to_string(ex.t) + " s: the pair at " + at(side ? ex.max_i : ex.min_i) + " and " +
                  at(side ? ex.max_j : ex.min_j) + " is " + (side ? "stretched" : "compressed") + " to " + std::to_string(r1) +
                  " of its reference length (" + std::to_string(r0) + " at t " + std::to_string(prev_.t) +
                  " s); at this rate it reaches the limit " + std::to_string(limit) + " at t " + std::to_string(f.t_hit_s) +
                  " s, before the end (" + std::to_string(sc.end_time_s) + " s), and the run would stop there: " + remedy);
    }
  }
  prev_ = ex;
}

void RunDriver::frame() {
  const bool relax = !sim_.integrator().advances_time();
  char name[64];
  std::snprintf(name, sizeof name, "frames/frame_%06ld.vtu", rec_.next_frame);
  sim_.check_state(true);
  watch_pairs();
  hooks_.write_frame(name);
  rec_.frame_times.push_back(sim_.state().t);
  ++rec_.next_frame;
  hooks_.write_series(pvd(rec_.frame_times));
  const auto e = sim_.energies();
  char row[320];
  std::snprintf(row, sizeof row, "%.6f,%ld,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e", sim_.state().t, sim_.state().step, e.kinetic, e.strain,
                e.external_work, e.constraint_work, e.growth_work, e.dissipated,
                e.external_work + e.constraint_work + e.growth_work - e.kinetic - e.strain - e.dissipated);
  rec_.energy_rows.push_back(row);
  // Energy watch: the stored and kinetic energy cannot exceed the work done on the body.
  if (!relax && e.external_work > 0 &&
      e.kinetic + e.strain > 1.1 * (e.external_work + std::max(0.0, e.constraint_work) + std::max(0.0, e.growth_work)) + 1e-12)
    throw NumericalError("step " + std::to_string(sim_.state().step) + " (t " + std::to_string(sim_.state().t) +
                         " s): kinetic + strain energy " + std::to_string(e.kinetic + e.strain) + " J exceeds the work done " +
                         std::to_string(e.external_work) + " J: the run is unstable (dt too large)");
}

void RunDriver::sample() {
  for (std::size_t k = 0; k < by_label_.size(); ++k) {
    const auto r = label_motion(sim_.model(), sim_.state(), by_label_[k].second, ps_.superior_z);
    char row[512];
    std::snprintf(row, sizeof row, "%.6f,%d,%s,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.6f,%.5f", sim_.state().t, by_label_[k].first,
                  seg::label_key(std::uint8_t(by_label_[k].first)).c_str(), units::si_to_mm(r.c1[0]), units::si_to_mm(r.c1[1]),
                  units::si_to_mm(r.c1[2]), units::si_to_mm(r.c1[0] - r.c0[0]), units::si_to_mm(r.c1[1] - r.c0[1]),
                  units::si_to_mm(r.c1[2] - r.c0[2]), ref_ml_[k] * r.J, r.J - 1, units::si_to_mm(r.umax));
    rec_.label_rows.push_back(row);
  }
  for (const auto& mk : ps_.markers) {
    const auto p = marker_position_mm(sim_, mk);
    char row[512];
    std::snprintf(row, sizeof row, "%.6f,%s,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f", sim_.state().t, mk.name.c_str(), p[0], p[1], p[2],
                  p[0] - mk.position_mm[0], p[1] - mk.position_mm[1], p[2] - mk.position_mm[2]);
    rec_.marker_rows.push_back(row);
  }
  ++rec_.next_marker;
}

bool RunDriver::run(long max_steps) {
  const auto& sc = sim_.scene();
  const bool relax = !sim_.integrator().advances_time();
  const long total = sim_.total_steps();
  const long ck_every = sc.checkpoint_every_steps;
  if (sim_.state().step == 0 && rec_.next_frame == 0) {
    frame();
    sample();
  }
  const auto t0 = std::chrono::steady_clock::now();
  const long step0 = sim_.state().step;
  bool stopped = false;
  while (true) {
    const auto& s = sim_.state();
    if (relax ? sim_.relax_converged() || s.step >= total : s.t >= sc.end_time_s - 1e-9 * sc.end_time_s) break;
    if (max_steps >= 0 && s.step >= max_steps) {
      stopped = true;
      break;
    }
    if (stop_requested()) {
      hooks_.checkpoint();
      throw Error(ExitCode::interrupted, "interrupted at step " + std::to_string(s.step) + " (t " + std::to_string(s.t) +
                                             " s); checkpoint written, continue with --resume");
    }
    sim_.step();
    if (!relax) {
      if (s.t >= double(rec_.next_marker) * sc.marker_interval_s - 1e-9 * sc.marker_interval_s) sample();
      const bool frame_due = s.t >= double(rec_.next_frame) * sc.frame_interval_s - 1e-9 * sc.frame_interval_s;
      if (frame_due) {
        frame();
        if (ck_every == 0) hooks_.checkpoint();
      }
      if (ck_every > 0 && s.step % ck_every == 0) hooks_.checkpoint();
    } else if (s.step % 500 == 0) {
      hooks_.debug("relax step " + std::to_string(s.step) + " residual " + std::to_string(sim_.residual()));
      if (s.step % 5000 == 0) hooks_.checkpoint();
    }
    const double frac =
        relax ? std::min(1.0, std::log(std::max(sim_.residual(), 1e-30)) / std::log(sc.relax_tolerance)) : s.t / sc.end_time_s;
    hooks_.progress(std::max(0.0, frac),
                    "step " + std::to_string(s.step) + (relax ? "" : "/" + std::to_string(total)) + ", t " + std::to_string(s.t) + " s");
  }
  wall_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  steps_ = sim_.state().step - step0;
  if (stopped) {
    hooks_.checkpoint();
    return false;
  }
  if (relax) {
    if (!sim_.relax_converged())
      throw NumericalError("relax did not converge in " + std::to_string(total) + " steps (residual " + std::to_string(sim_.residual()) +
                           ", tolerance " + std::to_string(sc.relax_tolerance) + ")");
    frame();
    sample();
  }
  hooks_.checkpoint();
  return true;
}

std::string RunDriver::markers_csv() const {
  std::string s = "time_s,marker,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm\n";
  for (const auto& r : rec_.marker_rows) s += r + "\n";
  return s;
}

std::string RunDriver::trajectories_csv() const {
  std::string s = "time_s,label,name,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm,volume_ml,volume_change,max_displacement_mm\n";
  for (const auto& r : rec_.label_rows) s += r + "\n";
  return s;
}

std::string RunDriver::energy_csv() const {
  std::string s = "time_s,step,kinetic_j,strain_j,external_work_j,constraint_work_j,growth_work_j,dissipated_j,balance_j\n";
  for (const auto& r : rec_.energy_rows) s += r + "\n";
  return s;
}

nlohmann::json RunDriver::results() const {
  double umax = 0, vmax = 0;
  const auto& m = sim_.model();
  const auto& dt = sim_.dt_info();
  const auto& s = sim_.state();
  for (std::size_t i = 0; i < m.n; ++i) {
    umax = std::max(umax, std::sqrt(std::pow(s.x[i] - m.X[i], 2) + std::pow(s.y[i] - m.Y[i], 2) + std::pow(s.z[i] - m.Z[i], 2)));
    vmax = std::max(vmax, std::sqrt(s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i]));
  }
  const double pss = wall_s_ > 0 ? double(steps_) * double(m.n) / wall_s_ : 0;
  const auto e = sim_.energies();
  nlohmann::json markers = nlohmann::json::object();
  for (const auto& mkr : ps_.markers) {
    const auto p = marker_position_mm(sim_, mkr);
    markers[mkr.name] = {{"final_mm", p},
                         {"displacement_mm", {p[0] - mkr.position_mm[0], p[1] - mkr.position_mm[1], p[2] - mkr.position_mm[2]}}};
  }
  nlohmann::json r = {
      {"status", "complete"},
      {"formulation", sim_.formulation().name()},
      {"integrator", sim_.integrator().name()},
      {"particles", m.n},
      {"pairs", m.pairs.pairs()},
      {"materials", material_summary(m)},
      {"steps", s.step},
      {"simulated_time_s", s.t},
      {"dt",
       {{"dt_s", dt.dt_s},
        {"limited_by", dt.limited_by},
        {"elastic_limit_s", dt.elastic_limit_s},
        {"viscous_limit_s", std::isfinite(dt.viscous_limit_s) ? nlohmann::json(dt.viscous_limit_s) : nlohmann::json(nullptr)},
        {"omega_max_rad_s", dt.omega_max},
        {"omega_lattice_rad_s", dt.omega_lattice},
        {"omega_measured_rad_s", dt.omega_measured},
        {"omega_loads_rad_s", dt.omega_loads},
        {"omega_mode_at_mm", solver::omega_mode_at_mm(m, dt)},
        {"seed_courant_dt_s", vmax > 0 ? nlohmann::json(0.2 * m.dl / vmax) : nlohmann::json(nullptr)},
        {"note", "the seeds' 0.2 dl / U_max is reported only: it is not a stability limit"}}},
      {"solver_wall_time_s", wall_s_},
      {"particle_steps_per_s", pss},
      {"pair_kernels", solver::pair_kernel_isa()},
      {"threads",
       {{"full_team", sim_.thread_tuner().max_threads()},
        {"tuner", sim_.thread_tuner().enabled()},
        {"steps_on_one_thread", sim_.thread_tuner().steps_on_one()},
        {"steps_on_full_team", sim_.thread_tuner().steps_on_full()},
        {"switches", sim_.thread_tuner().switches()}}},
      {"max_displacement_mm", units::si_to_mm(umax)},
      {"pair_ratio_range",
       {{"min", worst_min_},
        {"max", worst_max_},
        {"limits", {sim_.scene().min_stretch, sim_.scene().max_stretch}},
        {"note", "current over reference length of the neighbour pairs, over the frames"}}},
      {"energy_j",
       {{"kinetic", e.kinetic},
        {"strain", e.strain},
        {"external_work", e.external_work},
        {"constraint_work", e.constraint_work},
        {"growth_work", e.growth_work},
        {"dissipated", e.dissipated},
        {"balance", e.external_work + e.constraint_work + e.growth_work - e.kinetic - e.strain - e.dissipated}}},
      {"relax_residual", !sim_.integrator().advances_time() ? nlohmann::json(sim_.residual()) : nlohmann::json(nullptr)},
      {"target_surface", target_summary(sim_)},
      {"prescribed_particles", sim_.prescribed_particles()},
      {"pairs_between_lungs_dropped", sim_.model().pairs_between_lungs_dropped},
      {"viscosity_cg",
       sim_.viscosity() && sim_.viscosity()->updates()
           ? nlohmann::json({{"updates", sim_.viscosity()->updates()},
                             {"mean_iterations", double(sim_.viscosity()->total_iterations()) / double(sim_.viscosity()->updates())}})
           : nlohmann::json(nullptr)},
      {"stability", "stable: no NaN, pair stretch within bounds, energy within the work done"},
      {"labels", motion_summary(sim_, ps_)},
      {"markers", markers},
      {"frames", rec_.frame_times.size()},
  };
  return r;
}

}  // namespace lungmps
