// lungmps-simulate: particles.vtu + scene.json -> series.pvd + frames/*.vtu, final.vtu,
// markers.csv, tumor_trajectory.csv, energy.csv, simulate.json.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <cstring>
#include <sstream>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/stop.hpp"
#include "particles/units.hpp"
#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/csv.hpp"
#include "pipeline/sim_summary.hpp"
#include "pipeline/sha256.hpp"
#include "pipeline/stage.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "solver/mps_song.hpp"
#include "solver/registry.hpp"
#include "solver/simulation.hpp"
#include "solver/stability.hpp"

using namespace lungmps;
using namespace lungmps::solver;
namespace fs = std::filesystem;

namespace {

struct Driver {
  long next_frame = 0;
  long next_marker = 0;
  std::vector<double> frame_times;
  std::vector<std::string> marker_rows, energy_rows, label_rows;
  std::string particles_sha, scene_sha;
  nlohmann::json to_json() const {
    return {{"next_frame", next_frame}, {"next_marker", next_marker}, {"frame_times", frame_times},
            {"marker_rows", marker_rows}, {"energy_rows", energy_rows}, {"label_rows", label_rows},
            {"particles_sha", particles_sha}, {"scene_sha", scene_sha}};
  }
  void from_json(const nlohmann::json& j) {
    next_frame = j.at("next_frame");
    next_marker = j.at("next_marker");
    frame_times = j.at("frame_times").get<std::vector<double>>();
    marker_rows = j.at("marker_rows").get<std::vector<std::string>>();
    energy_rows = j.at("energy_rows").get<std::vector<std::string>>();
    label_rows = j.at("label_rows").get<std::vector<std::string>>();
    particles_sha = j.at("particles_sha");
    scene_sha = j.at("scene_sha");
  }
};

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

void write_state_vtu(const std::string& path, Simulation& sim, const ParticleSet& ps) {
  const auto& m = sim.model();
  const auto& s = sim.state();
  const std::size_t n = m.n;
  std::vector<double> x(n), y(n), z(n);
  VtuArray id{"id", 1, {}, {}, {}, ps.id}, label{"label", 1, {}, {}, ps.label, {}};
  VtuArray disp{"displacement_mm", 3, std::vector<double>(3 * n), {}, {}, {}};
  VtuArray vel{"velocity_m_s", 3, {}, std::vector<float>(3 * n), {}, {}};
  VtuArray pres{"pressure_pa", 1, {}, std::vector<float>(n), {}, {}};
  VtuArray vm{"von_mises_pa", 1, {}, std::vector<float>(n), {}, {}};
  std::vector<double> p, v;
  sim.formulation().stress_fields(s, p, v);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = units::si_to_mm(s.x[i]);
    y[i] = units::si_to_mm(s.y[i]);
    z[i] = units::si_to_mm(s.z[i]);
    disp.f64[3 * i] = units::si_to_mm(s.x[i] - m.X[i]);
    disp.f64[3 * i + 1] = units::si_to_mm(s.y[i] - m.Y[i]);
    disp.f64[3 * i + 2] = units::si_to_mm(s.z[i] - m.Z[i]);
    vel.f32[3 * i] = float(s.vx[i]);
    vel.f32[3 * i + 1] = float(s.vy[i]);
    vel.f32[3 * i + 2] = float(s.vz[i]);
    pres.f32[i] = float(p[i]);
    vm.f32[i] = float(v[i]);
  }
  write_points_vtu(path, x, y, z, {id, label, disp, vel, pres, vm}, {{"TimeValue", s.t}});
}

Vec3d marker_position_mm(const Simulation& sim, const Marker& mk) {
  Vec3d p{0, 0, 0};
  for (std::size_t k = 0; k < mk.particles.size(); ++k) {
    const auto i = mk.particles[k];
    p[0] += mk.weights[k] * units::si_to_mm(sim.state().x[i]);
    p[1] += mk.weights[k] * units::si_to_mm(sim.state().y[i]);
    p[2] += mk.weights[k] * units::si_to_mm(sim.state().z[i]);
  }
  return p;
}

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<char>((std::istreambuf_iterator<char>(f)), {});
}

}  // namespace

int main(int argc, char** argv) {
  StageDef def;
  def.name = "simulate";
  def.summary = "run the viscoelastic MPS solid solver through a breathing scene";
  def.description =
      "Runs the viscoelastic MPS solid solver on a particle set through the scene (validated JSON, see\n"
      "pipeline/scenes/). Writes series.pvd (physical times) + frames/frame_NNNNNN.vtu (displacement_mm,\n"
      "velocity_m_s, pressure_pa, von_mises_pa, label), final.vtu, markers.csv, tumor_trajectory.csv (every label: centroid, volume, max displacement over time), energy.csv and simulate.json.\n"
      "A checkpoint is kept; --resume continues a killed run to the same final state.";
  def.options = {{"particles", "FILE", "particles.vtu from lungmps-voxelize", true},
                 {"scene", "FILE", "scene JSON (schema_version 1)", true},
                 {"max-steps", "N", "stop after N steps (checkpoint written; the run can be resumed)", false},
                 {"resume", "", "continue from DIR/checkpoint.bin", false},
                 {"target-labels", "FILE[,..]", "end-state label map for target_surface loads (each label pulled to its own surface); several, "
                                                "comma-separated: the phases the target passes through in order, the last the end (a breathing cycle)", false},
                 {"start-labels", "FILE", "start-state label map the particles came from: the target surfaces move from its surfaces (default: from the particles' lattice cells)", false},
                 {"fixed-threads", "", "every step on all --threads (default: the team size is chosen by measurement, one thread "
                                       "where a busy machine makes the full team slower; the results are the same bits either way)", false},
                 {"target-displacement", "FILE", "displacement field (vector image, mm, LPS, on any grid; lungmps-register's displacement.mha) for prescribed_displacement constraints", false},
                 {"calibrate-to", "FILE", "end-state label map: scale every load by one factor so that each lung's SI extent matches it", false},
                 {"pair-kernels", "ISA", "build of mps_song's SIMD pair kernels: auto (default, the widest this CPU runs), avx512, avx2, base", false}};
  def.run = [&](StageContext& ctx) {
    const std::string pp = ctx.arg("particles"), sp = ctx.arg("scene");
    if (ctx.has("pair-kernels")) set_pair_kernel_isa(ctx.arg("pair-kernels"));
    ctx.add_input("particles", pp);
    ctx.add_input("scene", sp);
    // (the checkpoint identifies its run by these two hashes)
    const auto scene = read_scene_file(sp);
    write_json_atomic(ctx.output("scene.effective.json"), scene.effective);
    const auto ps = read_particles_vtu(pp);
    ctx.log.info("particles " + pp + ": " + std::to_string(ps.size()) + " at " + std::to_string(ps.spacing_mm) + " mm");
    TargetSurfaces targets;
    if (ctx.has("start-labels") && !ctx.has("target-labels"))
      throw UsageError("--start-labels needs --target-labels (it only sets where the target surfaces start)");
    std::vector<std::string> target_files;
    if (ctx.has("target-labels")) {
      for (const auto& f : split_csv_line(ctx.arg("target-labels")))
        if (!f.empty()) target_files.push_back(f);
      if (target_files.empty()) throw UsageError("--target-labels: no file given");
      if (target_files.size() > 1 && !ctx.has("start-labels"))
        throw UsageError("--target-labels with " + std::to_string(target_files.size()) + " phases needs --start-labels (where the cycle starts)");
      for (std::size_t m = 0; m < target_files.size(); ++m)
        ctx.add_input(target_files.size() == 1 ? std::string("target_labels") : "target_labels_" + std::to_string(m + 1), target_files[m]);
      auto end = seg::read_labels(target_files.back());
      std::vector<LabelVolume> via;  // the phases before the last, on the end grid
      for (std::size_t m = 0; m + 1 < target_files.size(); ++m) via.push_back(seg::resample_nearest(seg::read_labels(target_files[m]), end.grid));
      targets.via_sdf_mm.resize(via.size());
      LabelVolume start_labels;
      if (ctx.has("start-labels")) {
        ctx.add_input("start_labels", ctx.arg("start-labels"));
        start_labels = seg::resample_nearest(seg::read_labels(ctx.arg("start-labels")), end.grid);
      }
      std::vector<bool> in_particles(256, false);
      for (auto l : ps.label) in_particles[l] = true;
      // Only the labels a target_surface load pulls (a load without labels pulls every label).
      std::vector<bool> pulled(256, false);
      for (const auto& ld : scene.loads) {
        if (ld.type != "target_surface") continue;
        if (ld.region.labels.empty()) std::fill(pulled.begin(), pulled.end(), true);
        for (long l : ld.region.labels)
          if (l >= 0 && l < 256) pulled[std::size_t(l)] = true;
      }
      // The fields are needed near the pulled tissue only: the maps are cropped to the box of the
      // pulled labels' voxels (end, start, the phases) and the particles, grown by 40 mm (the
      // pleural closing's 10 mm, the 20 mm about the surfaces the solver keeps of the fields, and
      // a margin), and each label's fields are computed in its own such box, +far outside it
      // (a label's particles read its own fields only). Inside a box every distance is the full
      // grid's (all the label's voxels lie inside, with a ring of background about them), so the
      // run is the same bits (sample_ct's final state, byte for byte) in a fraction of the set-up.
      std::array<long, 3> margin;
      for (int a = 0; a < 3; ++a) margin[std::size_t(a)] = long(std::ceil(40.0 / end.grid.spacing[std::size_t(a)]));
      auto box_of = [&](const std::function<bool(std::uint8_t)>& take) {
        LabelVolume keep(end.grid);
        auto mark = [&](const LabelVolume& v) {
          for (std::size_t q = 0; q < v.data.size(); ++q)
            if (take(v.data[q])) keep.data[q] = 1;
        };
        mark(end);
        if (!start_labels.data.empty()) mark(start_labels);
        for (const auto& v : via) mark(v);
        for (std::size_t i = 0; i < ps.size(); ++i) {
          std::size_t q;
          if (take(ps.label[i]) && end.grid.nearest_voxel(ps.position(i), &q)) keep.data[q] = 1;
        }
        return seg::bounding_box(keep, margin);
      };
      if (const auto box = box_of([&](std::uint8_t l) { return bool(pulled[l]); }); !box.empty()) {
        end = seg::crop(end, box);
        if (!start_labels.data.empty()) start_labels = seg::crop(start_labels, box);
        for (auto& v : via) v = seg::crop(v, box);
      }
      constexpr float far_mm = 1e4f;
      auto embed = [&](const Volume<float>& sub, const seg::Box& b) {
        Volume<float> full(end.grid);
        std::fill(full.data.begin(), full.data.end(), far_mm);
        seg::paste(full, sub, b);
        return full;
      };
      std::vector<std::size_t> cnt(256, 0);
      for (auto l : end.data) ++cnt[l];
      // The pleural surface: a label with its airway canals and vessel gaps closed (10 mm) and
      // filled, so that particles are pulled to the outer surface only; start and end alike.
      auto pleural = [](const LabelVolume& m) { return seg::fill_holes(seg::closing(m, 10.0)); };
      for (int l = 1; l < 256; ++l) {
        if (!cnt[std::size_t(l)] || !in_particles[std::size_t(l)] || !pulled[std::size_t(l)]) continue;
        targets.labels.push_back(std::uint8_t(l));
        const auto b = box_of([l](std::uint8_t x) { return x == l; });
        auto field = [&](const LabelVolume& mask) { return embed(seg::surface_signed_distance_mm(mask), b); };
        targets.sdf_mm.push_back(field(pleural(seg::select_label(seg::crop(end, b), std::uint8_t(l)))));
        for (std::size_t m = 0; m < via.size(); ++m) {
          const auto mask = pleural(seg::select_label(seg::crop(via[m], b), std::uint8_t(l)));
          if (std::find(mask.data.begin(), mask.data.end(), std::uint8_t(1)) == mask.data.end())
            throw InputError(target_files[m] + ": has no voxel of label " + std::to_string(l) + ", which the particles carry and the last phase has");
          targets.via_sdf_mm[m].push_back(field(mask));
        }
        // The start surface of the same label: from the start label map when given (on the end
        // grid), so that the particles keep their offsets from the true start surface and move by
        // the surface's motion; otherwise from the particles themselves (their lattice cells on the
        // end grid, smoothed over half a spacing). The target moves from it to the end surface
        // along the load's profile.
        if (!start_labels.data.empty()) {
          const auto start = pleural(seg::select_label(seg::crop(start_labels, b), std::uint8_t(l)));
          if (std::find(start.data.begin(), start.data.end(), std::uint8_t(1)) == start.data.end())
            throw InputError(ctx.arg("start-labels") + ": has no voxel of label " + std::to_string(l) +
                             ", which the particles carry and a target_surface load pulls (give the label map the particles came from)");
          targets.start_sdf_mm.push_back(field(start));
          // The particles must have come from this map: each of this label's particles lies inside
          // its start surface (its cell centre within the label; allow one spacing for the
          // lattice's staircase and dropped thin tissue).
          std::size_t outside = 0, of = 0;
          for (std::size_t i = 0; i < ps.size(); ++i) {
            if (ps.label[i] != l) continue;
            ++of;
            outside += sample_trilinear(targets.start_sdf_mm.back(), ps.position(i)) > ps.spacing_mm;
          }
          if (outside > of / 20)
            throw InputError(ctx.arg("start-labels") + ": " + std::to_string(outside) + " of the " + std::to_string(of) +
                             " particles of label " + std::to_string(l) + " lie more than one spacing outside its label " +
                             std::to_string(l) + " (give the label map the particles came from)");
        } else {
          const auto start = pleural(particle_mask(ps, seg::box_grid(end.grid, b), {std::uint8_t(l)}));
          targets.start_sdf_mm.push_back(embed(seg::gaussian_smooth(seg::surface_signed_distance_mm(start), 0.5 * ps.spacing_mm), b));
        }
        {
          // How far the end surface lies outside the start surface, over this label's surface particles.
          double sum = 0, sum_abs = 0;
          std::size_t k = 0;
          for (std::size_t i = 0; i < ps.size(); ++i) {
            if (ps.label[i] != l || ps.surface[i] != 1) continue;
            const double d = sample_trilinear(targets.start_sdf_mm.back(), ps.position(i)) - sample_trilinear(targets.sdf_mm.back(), ps.position(i));
            sum += d;
            sum_abs += std::fabs(d);
            ++k;
          }
          if (k)
            ctx.log.info("target surface for label " + std::to_string(l) + ": the end surface lies " + std::to_string(sum / double(k)) +
                         " mm outside the start surface on average over " + std::to_string(k) + " surface particles (mean |.| " +
                         std::to_string(sum_abs / double(k)) + " mm)");
        }
        ctx.log.info("target surface for label " + std::to_string(l) + ": " +
                     std::to_string(double(cnt[std::size_t(l)]) * end.grid.voxel_volume_mm3() / 1000) + " ml");
      }
      if (targets.labels.empty())
        throw InputError(target_files.back() + ": shares no label with the particles that a target_surface load pulls");
      if (!via.empty())
        ctx.log.info("target surface: " + std::to_string(target_files.size()) + " phases in order, each leg an equal share of the profile");
      if (cnt[3]) {
        targets.airway_distance_mm = seg::signed_distance_mm(seg::select_label(end, 3));
        targets.clearance_mm = 10;
        ctx.log.info("target surface: particles within 10 mm of the airways are not pulled");
      }
    }
    VectorVolume displacement;
    if (ctx.has("target-displacement")) {
      ctx.add_input("target_displacement", ctx.arg("target-displacement"));
      displacement = seg::read_vector(ctx.arg("target-displacement"));
    }
    // Calibration (seed style): one factor on every load, found with the secant method on the SI
    // extent of the lungs, which is what a diaphragm load controls and what the seeds compare (a
    // nu = 0.46 solid hardly changes volume, so matching the volume would drive the load to extremes).
    double load_scale = 1;
    nlohmann::json calibration = nullptr;
    // What the model finds wrong with the particles themselves (two at one place) names their file.
    auto make_simulation = [&] {
      try {
        auto sim = std::make_unique<Simulation>(ps, scene, targets.labels.empty() ? nullptr : &targets,
                                                displacement.data.empty() ? nullptr : &displacement);
        sim->thread_tuner().set_enabled(!ctx.has("fixed-threads"));
        return sim;
      } catch (const InputError& e) {
        throw InputError(pp + ": " + e.what());
      }
    };
    if (ctx.has("calibrate-to")) {
      ctx.add_input("calibrate_to", ctx.arg("calibrate-to"));
      const auto end = seg::read_labels(ctx.arg("calibrate-to"));
      std::vector<int> lungs;
      for (int l : {label::right_lung, label::left_lung})
        if (std::count(ps.label.begin(), ps.label.end(), std::uint8_t(l))) lungs.push_back(l);
      if (lungs.empty()) throw InputError(pp + ": no lung particles (labels 1, 2) to calibrate");
      auto particle_si = [&](const std::vector<double>& z, int l) {
        double lo = 1e300, hi = -1e300;
        for (std::size_t i = 0; i < ps.size(); ++i)
          if (ps.label[i] == l) { lo = std::min(lo, z[i]); hi = std::max(hi, z[i]); }
        return hi - lo;
      };
      double target_gain = 0;
      for (int l : lungs) {
        const auto st = seg::label_stats(end, std::uint8_t(l));
        if (!st.voxels) throw InputError(ctx.arg("calibrate-to") + ": has no label " + std::to_string(l) + " to calibrate against");
        const double end_si = st.bbox_max_mm[2] - st.bbox_min_mm[2] + end.grid.spacing[2];
        target_gain += (end_si - (particle_si(ps.z, l) + ps.spacing_mm)) / double(lungs.size());
      }
      auto gain_at = [&](double scale) {
        const auto trial_ptr = make_simulation();
        Simulation& trial = *trial_ptr;
        trial.set_load_scale(scale);
        // relax does not advance time: it stops when converged, or at its step limit (an error: the
        // trial's answer would be an unconverged state).
        const bool relax = scene.integrator == "relax";
        while (trial.state().t < scene.end_time_s - 1e-9 * scene.end_time_s && !trial.relax_converged()) {
          if (relax && trial.state().step >= scene.relax_max_steps)
            throw NumericalError("--calibrate-to: the relax trial run at load scale " + std::to_string(scale) + " did not converge in " +
                                 std::to_string(scene.relax_max_steps) + " steps (integrator.max_steps; residual " +
                                 std::to_string(trial.residual()) + ", tolerance " + std::to_string(scene.relax_tolerance) + ")");
          trial.step();
        }
        std::vector<double> z(ps.size());
        for (std::size_t i = 0; i < ps.size(); ++i) z[i] = units::si_to_mm(trial.state().z[i]);
        double g = 0;
        for (int l : lungs) g += (particle_si(z, l) - particle_si(ps.z, l)) / double(lungs.size());
        return g;
      };
      nlohmann::json iters = nlohmann::json::array();
      double s0 = 1, g0 = gain_at(s0);
      iters.push_back({{"scale", s0}, {"si_gain_mm", g0}});
      ctx.log.info("calibration: target SI gain " + std::to_string(target_gain) + " mm; scale 1 gives " + std::to_string(g0) + " mm");
      double s1 = g0 != 0 ? s0 * target_gain / g0 : 2, g1 = 0;
      for (int it = 0; it < 6; ++it) {
        s1 = std::clamp(s1, 0.01, 100.0);
        g1 = gain_at(s1);
        iters.push_back({{"scale", s1}, {"si_gain_mm", g1}});
        ctx.log.info("calibration: scale " + std::to_string(s1) + " gives " + std::to_string(g1) + " mm");
        if (std::fabs(g1 - target_gain) < 0.25) break;
        const double next = g1 != g0 ? s1 + (target_gain - g1) * (s1 - s0) / (g1 - g0) : s1 * 1.5;
        s0 = s1;
        g0 = g1;
        s1 = next;
      }
      load_scale = s1;
      calibration = {{"measure", "mean SI extent gain of the lungs (mm)"}, {"target_si_gain_mm", target_gain},
                     {"iterations", iters}, {"load_scale", load_scale}, {"final_si_gain_mm", g1}};
    }
    const auto sim_ptr = make_simulation();
    Simulation& sim = *sim_ptr;
    sim.set_load_scale(load_scale);
    // A surface load whose nodal forces do not balance (net force above 5 % of their magnitudes'
    // sum: a one-sided region, open sides) drives a rigid motion unless something holds the body.
    nlohmann::json unbalanced = nlohmann::json::array();
    const bool held = std::any_of(sim.model().fixed_mask.begin(), sim.model().fixed_mask.end(), [](std::uint8_t m) { return m != 0; });
    for (std::size_t k = 0; k < sim.loads().size() && !held; ++k) {
      const auto& ld = sim.loads()[k];
      if (ld.per_mass || !(ld.total_n > 0)) continue;
      double f[3] = {0, 0, 0};
      for (std::size_t q = 0; q < ld.fx.size(); ++q) {
        f[0] += ld.fx[q];
        f[1] += ld.fy[q];
        f[2] += ld.fz[q];
      }
      const double ratio = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) / ld.total_n;
      if (ratio > 0.05) {
        ctx.log.warn(sp + ": loads[" + std::to_string(k) + "] (" + ld.type + ") is unbalanced: its net force is " +
                     std::to_string(100 * ratio) + " % of its magnitude (open sides or a one-sided region) and no " +
                     "constraint holds the body: it moves as a whole");
        unbalanced.push_back({{"load", k}, {"type", ld.type}, {"net_fraction", ratio}});
      }
    }
    const auto& dt = sim.dt_info();
    ctx.log.info(sim.formulation().name() + ", " + scene.integrator + ": " + std::to_string(sim.model().pairs.pairs()) +
                 " pairs" + (sim.model().pairs_between_lungs_dropped ? " (" + std::to_string(sim.model().pairs_between_lungs_dropped) + " between the two lungs left out: separate bodies)" : std::string()) + "; omega_max " + std::to_string(dt.omega_max) + " rad/s (lattice " + std::to_string(dt.omega_lattice) +
                 ", measured " + std::to_string(dt.omega_measured) + "), dt " + std::to_string(dt.dt_s) + " s set by " +
                 dt.limited_by + (sim.viscosity_on() ? ", viscosity on" : ", no viscosity") +
                 (sim.formulation().name() == "mps_song" ? "; pair kernels " + pair_kernel_isa() : ""));

    Driver drv;
    drv.particles_sha = ctx.inputs[0]["sha256"];
    drv.scene_sha = ctx.inputs[1]["sha256"];
    const fs::path ckpt = ctx.output("checkpoint.bin");
    if (ctx.has("resume")) {
      if (!fs::exists(ckpt)) {
        ctx.log.warn("--resume: no checkpoint in " + ctx.out.string() + "; starting from the beginning");
      } else {
        const auto bytes = read_bytes(ckpt);
        std::uint64_t len = 0;
        if (bytes.size() < 8) throw InputError(ckpt.string() + ": truncated checkpoint");
        std::memcpy(&len, bytes.data(), 8);
        if (8 + len > bytes.size()) throw InputError(ckpt.string() + ": truncated checkpoint");
        sim.load(std::vector<char>(bytes.begin() + 8, bytes.begin() + 8 + long(len)));
        drv.from_json(nlohmann::json::parse(std::string(bytes.begin() + 8 + long(len), bytes.end())));
        if (drv.particles_sha != ctx.inputs[0]["sha256"] || drv.scene_sha != ctx.inputs[1]["sha256"])
          throw UsageError("--resume: " + ckpt.string() + " belongs to other particles or another scene");
        ctx.log.info("resumed at step " + std::to_string(sim.state().step) + ", t " + std::to_string(sim.state().t) + " s");
      }
    }
    fs::create_directories(ctx.output("frames"));
    const bool relax = scene.integrator == "relax";
    const long total = sim.total_steps();
    long max_steps = -1;
    if (ctx.has("max-steps")) {
      const double m = parse_number_list("max-steps", ctx.arg("max-steps"), 1)[0];
      if (!(m >= 1 && m <= 1e12 && m == std::floor(m))) throw UsageError("--max-steps: must be a whole number >= 1, not " + ctx.arg("max-steps"));
      max_steps = long(m);
    }
    const long ck_every = scene.checkpoint_every_steps;
    auto checkpoint = [&]() {
      const auto b = sim.save();
      const std::string j = drv.to_json().dump();
      write_atomic(ckpt, [&](const std::string& t) {
        std::ofstream f(t, std::ios::binary);
        const std::uint64_t len = b.size();
        f.write(reinterpret_cast<const char*>(&len), 8);
        f.write(b.data(), std::streamsize(b.size()));
        f.write(j.data(), std::streamsize(j.size()));
        if (!f) throw InputError(ckpt.string() + ": cannot write the checkpoint");
      });
    };
    // The pair watch at every frame: the most compressed and stretched pairs, and a forecast of
    // when each would reach its stability limit at the rate since the last frame (one warning each,
    // with where and the remedy, long before the step that would stop the run).
    solver::Simulation::PairExtremes prev_pairs;
    double worst_min = 1, worst_max = 1;
    bool warned_min = false, warned_max = false;
    auto watch_pairs = [&]() {
      const auto& ex = sim.pair_extremes();
      worst_min = std::min(worst_min, ex.min_ratio);
      worst_max = std::max(worst_max, ex.max_ratio);
      auto at = [&](std::size_t i) {
        char b[80];
        std::snprintf(b, sizeof b, "(%.1f, %.1f, %.1f) mm", ps.x[i], ps.y[i], ps.z[i]);
        return std::string(b);
      };
      ctx.log.debug("pairs at t " + std::to_string(ex.t) + " s: most compressed " + std::to_string(ex.min_ratio) + " at " + at(ex.min_i) +
                    ", most stretched " + std::to_string(ex.max_ratio) + " at " + at(ex.max_i));
      if (prev_pairs.t >= 0 && ex.t > prev_pairs.t) {
        bool target = false, relieved = false;
        for (const auto& l : scene.loads)
          if (l.type == "target_surface") {
            target = true;
            relieved = relieved || l.relief_ratio > 0;
          }
        const std::string remedy = !target ? "a smaller load, a softer profile or a coarser spacing"
                                   : relieved ? "a coarser spacing, support_exponent 2 in the target_surface load "
                                                "(pipeline/scenes/surface_driven_capped.json) or a smaller max_pull_mm"
                                              : "relief_ratio 0.8 in the target_surface load, a coarser spacing, or a smaller max_pull_mm";
        for (int side = 0; side < 2; ++side) {
          bool& warned = side ? warned_max : warned_min;
          if (warned) continue;
          const double r0 = side ? prev_pairs.max_ratio : prev_pairs.min_ratio, r1 = side ? ex.max_ratio : ex.min_ratio;
          const double limit = side ? scene.max_stretch : scene.min_stretch;
          const auto f = solver::forecast_fold(prev_pairs.t, r0, ex.t, r1, limit, scene.end_time_s);
          if (!f.warn) continue;
          warned = true;
          ctx.log.warn("t " + std::to_string(ex.t) + " s: the pair at " + at(side ? ex.max_i : ex.min_i) + " and " +
                       at(side ? ex.max_j : ex.min_j) + " is " + (side ? "stretched" : "compressed") + " to " + std::to_string(r1) +
                       " of its reference length (" + std::to_string(r0) + " at t " + std::to_string(prev_pairs.t) +
                       " s); at this rate it reaches the limit " + std::to_string(limit) + " at t " + std::to_string(f.t_hit_s) +
                       " s, before the end (" + std::to_string(scene.end_time_s) + " s), and the run would stop there: " + remedy);
        }
      }
      prev_pairs = ex;
    };
    auto write_frame = [&]() {
      char name[64];
      std::snprintf(name, sizeof name, "frames/frame_%06ld.vtu", drv.next_frame);
      sim.check_state(true);
      watch_pairs();
      write_atomic(ctx.output(name), [&](const std::string& t) { write_state_vtu(t, sim, ps); });
      drv.frame_times.push_back(sim.state().t);
      ++drv.next_frame;
      write_text_atomic(ctx.output("series.pvd"), pvd(drv.frame_times));
      const auto e = sim.energies();
      char row[256];
      std::snprintf(row, sizeof row, "%.6f,%ld,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e", sim.state().t, sim.state().step, e.kinetic, e.strain,
                    e.external_work, e.constraint_work, e.dissipated,
                    e.external_work + e.constraint_work - e.kinetic - e.strain - e.dissipated);
      drv.energy_rows.push_back(row);
      // Energy watch: the stored and kinetic energy cannot exceed the work done on the body.
      if (!relax && e.external_work > 0 && e.kinetic + e.strain > 1.1 * (e.external_work + std::max(0.0, e.constraint_work)) + 1e-12)
        throw NumericalError("step " + std::to_string(sim.state().step) + " (t " + std::to_string(sim.state().t) +
                             " s): kinetic + strain energy " + std::to_string(e.kinetic + e.strain) +
                             " J exceeds the work done " + std::to_string(e.external_work) + " J: the run is unstable (dt too large)");
    };
    // Every label's trajectory (tumor_trajectory.csv): centroid, its displacement, the volume of
    // the best-fit affine map (reference particle volume x det F) and the largest displacement.
    const auto by_label = particles_by_label(ps);
    std::vector<double> ref_ml;
    for (const auto& [l, idx] : by_label) {
      double v = 0;
      for (auto i : idx) v += ps.volume_mm3[i] / 1000.0;
      ref_ml.push_back(v);
    }
    auto sample_markers = [&]() {
      for (std::size_t k = 0; k < by_label.size(); ++k) {
        const auto r = label_motion(sim.model(), sim.state(), by_label[k].second, ps.superior_z);
        char row[512];
        std::snprintf(row, sizeof row, "%.6f,%d,%s,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.6f,%.5f", sim.state().t, by_label[k].first,
                      seg::label_key(std::uint8_t(by_label[k].first)).c_str(), r.c1[0] * 1e3, r.c1[1] * 1e3, r.c1[2] * 1e3, (r.c1[0] - r.c0[0]) * 1e3,
                      (r.c1[1] - r.c0[1]) * 1e3, (r.c1[2] - r.c0[2]) * 1e3, ref_ml[k] * r.J, r.J - 1, r.umax * 1e3);
        drv.label_rows.push_back(row);
      }
      for (const auto& mk : ps.markers) {
        const auto p = marker_position_mm(sim, mk);
        char row[512];
        std::snprintf(row, sizeof row, "%.6f,%s,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f", sim.state().t, mk.name.c_str(), p[0], p[1], p[2],
                      p[0] - mk.position_mm[0], p[1] - mk.position_mm[1], p[2] - mk.position_mm[2]);
        drv.marker_rows.push_back(row);
      }
      ++drv.next_marker;
    };
    if (sim.state().step == 0 && drv.next_frame == 0) {
      write_frame();
      sample_markers();
    }
    const double t0 = ctx.log.elapsed_s();
    const long step0 = sim.state().step;
    bool stopped = false;
    while (true) {
      const auto& s = sim.state();
      if (relax ? sim.relax_converged() || s.step >= total : s.t >= scene.end_time_s - 1e-9 * scene.end_time_s) break;
      if (max_steps >= 0 && s.step >= max_steps) { stopped = true; break; }
      if (stop_requested()) {
        checkpoint();
        throw Error(ExitCode::interrupted, "interrupted at step " + std::to_string(s.step) + " (t " + std::to_string(s.t) +
                                               " s); checkpoint written, continue with --resume");
      }
      sim.step();
      if (!relax) {
        if (s.t >= double(drv.next_marker) * scene.marker_interval_s - 1e-9 * scene.marker_interval_s) sample_markers();
        const bool frame_due = s.t >= double(drv.next_frame) * scene.frame_interval_s - 1e-9 * scene.frame_interval_s;
        if (frame_due) {
          write_frame();
          if (ck_every == 0) checkpoint();
        }
        if (ck_every > 0 && s.step % ck_every == 0) checkpoint();
      } else if (s.step % 500 == 0) {
        ctx.log.debug("relax step " + std::to_string(s.step) + " residual " + std::to_string(sim.residual()));
        if (s.step % 5000 == 0) checkpoint();
      }
      const double frac = relax ? std::min(1.0, std::log(std::max(sim.residual(), 1e-30)) / std::log(scene.relax_tolerance))
                                : s.t / scene.end_time_s;
      ctx.log.progress(std::max(0.0, frac), "step " + std::to_string(s.step) + (relax ? "" : "/" + std::to_string(total)) +
                                                 ", t " + std::to_string(s.t) + " s");
    }
    const double wall = ctx.log.elapsed_s() - t0;
    const long steps_done = sim.state().step - step0;
    if (stopped) {
      checkpoint();
      ctx.log.info("stopped at --max-steps " + std::to_string(max_steps) + "; checkpoint written, continue with --resume");
      ctx.results = {{"status", "incomplete"}, {"step", sim.state().step}, {"t_s", sim.state().t}};
      return;
    }
    if (relax) {
      if (!sim.relax_converged())
        throw NumericalError("relax did not converge in " + std::to_string(total) + " steps (residual " +
                             std::to_string(sim.residual()) + ", tolerance " + std::to_string(scene.relax_tolerance) + ")");
      write_frame();
      sample_markers();
    }
    checkpoint();
    write_atomic(ctx.output("final.vtu"), [&](const std::string& t) { write_state_vtu(t, sim, ps); });
    std::string mk = "time_s,marker,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm\n";
    for (const auto& r : drv.marker_rows) mk += r + "\n";
    write_text_atomic(ctx.output("markers.csv"), mk);
    std::string tr = "time_s,label,name,x_mm,y_mm,z_mm,dx_mm,dy_mm,dz_mm,volume_ml,volume_change,max_displacement_mm\n";
    for (const auto& r : drv.label_rows) tr += r + "\n";
    write_text_atomic(ctx.output("tumor_trajectory.csv"), tr);
    std::string en = "time_s,step,kinetic_j,strain_j,external_work_j,constraint_work_j,dissipated_j,balance_j\n";
    for (const auto& r : drv.energy_rows) en += r + "\n";
    write_text_atomic(ctx.output("energy.csv"), en);
    for (const char* o : {"series.pvd", "final.vtu", "markers.csv", "tumor_trajectory.csv", "energy.csv", "scene.effective.json"})
      ctx.add_output(o);

    double umax = 0, vmax = 0;
    const auto& m = sim.model();
    const auto& s = sim.state();
    for (std::size_t i = 0; i < m.n; ++i) {
      umax = std::max(umax, std::sqrt(std::pow(s.x[i] - m.X[i], 2) + std::pow(s.y[i] - m.Y[i], 2) + std::pow(s.z[i] - m.Z[i], 2)));
      vmax = std::max(vmax, std::sqrt(s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i]));
    }
    const double pss = wall > 0 ? double(steps_done) * double(m.n) / wall : 0;
    const auto e = sim.energies();
    nlohmann::json markers = nlohmann::json::object();
    for (const auto& mkr : ps.markers) {
      const auto p = marker_position_mm(sim, mkr);
      markers[mkr.name] = {{"final_mm", p}, {"displacement_mm", {p[0] - mkr.position_mm[0], p[1] - mkr.position_mm[1], p[2] - mkr.position_mm[2]}}};
    }
    // A target through phases: when it reaches each and the frame written then (frames are written
    // every frame_interval_s: a phase between two is named with a warning).
    nlohmann::json phases = nullptr;
    if (target_files.size() > 1) {
      phases = nlohmann::json::array();
      const solver::LoadSpec* tl = nullptr;
      for (const auto& ld : scene.loads)
        if (ld.type == "target_surface" && !tl) tl = &ld;
      const auto times = phase_times(tl->profile, target_files.size(), scene.end_time_s);
      for (std::size_t ph = 0; ph < times.size(); ++ph) {
        const double t = times[ph];
        nlohmann::json row = {{"phase", ph + 1}, {"labels", target_files[ph]}, {"time_s", std::isnan(t) ? nlohmann::json(nullptr) : nlohmann::json(t)}};
        if (!std::isnan(t)) {
          const long f = std::lround(t / scene.frame_interval_s);
          char name[64];
          std::snprintf(name, sizeof name, "frames/frame_%06ld.vtu", f);
          if (std::fabs(double(f) * scene.frame_interval_s - t) < 1e-6 && fs::exists(ctx.out / name)) row["frame"] = name;
          else ctx.log.warn("target phase " + std::to_string(ph + 1) + " (" + target_files[ph] + ") is reached at t = " + std::to_string(t) +
                            " s, between frames: set output.frame_interval_s to divide the phase interval");
        } else {
          ctx.log.warn("target phase " + std::to_string(ph + 1) + " (" + target_files[ph] + ") is not reached by time.end_s");
        }
        phases.push_back(row);
      }
    }
    ctx.results = {{"status", "complete"},
                   {"formulation", sim.formulation().name()},
                   {"integrator", scene.integrator},
                   {"particles", m.n},
                   {"pairs", m.pairs.pairs()},
                   {"materials", material_summary(m)},
                   {"steps", s.step},
                   {"simulated_time_s", s.t},
                   {"dt", {{"dt_s", dt.dt_s}, {"limited_by", dt.limited_by}, {"elastic_limit_s", dt.elastic_limit_s},
                           {"viscous_limit_s", std::isfinite(dt.viscous_limit_s) ? nlohmann::json(dt.viscous_limit_s) : nlohmann::json(nullptr)},
                           {"omega_max_rad_s", dt.omega_max}, {"omega_lattice_rad_s", dt.omega_lattice},
                           {"omega_measured_rad_s", dt.omega_measured},
                           {"seed_courant_dt_s", vmax > 0 ? nlohmann::json(0.2 * m.dl / vmax) : nlohmann::json(nullptr)},
                           {"note", "the seeds' 0.2 dl / U_max is reported only: it is not a stability limit"}}},
                   {"solver_wall_time_s", wall},
                   {"particle_steps_per_s", pss},
                   {"pair_kernels", pair_kernel_isa()},
                   {"threads", {{"full_team", sim.thread_tuner().max_threads()}, {"tuner", sim.thread_tuner().enabled()},
                                {"steps_on_one_thread", sim.thread_tuner().steps_on_one()},
                                {"steps_on_full_team", sim.thread_tuner().steps_on_full()}, {"switches", sim.thread_tuner().switches()}}},
                   {"max_displacement_mm", units::si_to_mm(umax)},
                   {"pair_ratio_range", {{"min", worst_min}, {"max", worst_max}, {"limits", {scene.min_stretch, scene.max_stretch}},
                                         {"note", "current over reference length of the neighbour pairs, over the frames"}}},
                   {"energy_j", {{"kinetic", e.kinetic}, {"strain", e.strain}, {"external_work", e.external_work},
                                 {"constraint_work", e.constraint_work}, {"dissipated", e.dissipated},
                                 {"balance", e.external_work + e.constraint_work - e.kinetic - e.strain - e.dissipated}}},
                   {"relax_residual", relax ? nlohmann::json(sim.residual()) : nlohmann::json(nullptr)},
                   {"target_surface", target_summary(sim)},
                   {"prescribed_particles", sim.prescribed_particles()},
                   {"pairs_between_lungs_dropped", sim.model().pairs_between_lungs_dropped},
                   {"unbalanced_loads", unbalanced},
                   {"viscosity_cg", sim.viscosity() && sim.viscosity()->updates()
                                        ? nlohmann::json({{"updates", sim.viscosity()->updates()},
                                                          {"mean_iterations", double(sim.viscosity()->total_iterations()) / double(sim.viscosity()->updates())}})
                                        : nlohmann::json(nullptr)},
                   {"stability", "stable: no NaN, pair stretch within bounds, energy within the work done"},
                   {"labels", motion_summary(sim, ps)},
                   {"markers", markers},
                   {"frames", drv.frame_times.size()},
                   {"target_phases", phases},
                   {"calibration", calibration}};
    ctx.log.info(std::to_string(s.step) + " steps, " + std::to_string(pss / 1e6) + " M particle-steps/s, max displacement " +
                 std::to_string(units::si_to_mm(umax)) + " mm");
  };
  return run_stage(def, argc, argv);
}
