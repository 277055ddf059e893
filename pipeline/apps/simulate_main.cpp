// lungmps-simulate: particles.vtu + scene.json -> series.pvd + frames/*.vtu, final.vtu,
// markers.csv, tumor_trajectory.csv, energy.csv, simulate.json.
// The stage is thin: the target fields and maps (pipeline/simulate/target_fields), the calibration
// (calibration), the run driver and its results (run_driver) and the reports (sim_summary) are
// library code with unit tests; here are the files.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <algorithm>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "particles/labels.hpp"
#include "particles/units.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/simulate/alignment.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/simulate/calibration.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/simulate/run_driver.hpp"
#include "pipeline/simulate/sim_summary.hpp"
#include "pipeline/stage/stage.hpp"
#include "pipeline/simulate/state_vtu.hpp"
#include "pipeline/simulate/target_fields.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "solver/checkpoint.hpp"
#include "solver/mps_song.hpp"
#include "solver/registry.hpp"
#include "solver/simulation.hpp"

using namespace lungmps;
using namespace lungmps::solver;
namespace fs = std::filesystem;

namespace {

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
      "velocity_m_s, pressure_pa, von_mises_pa, label), final.vtu, markers.csv, tumor_trajectory.csv (every label: centroid, volume, max "
      "displacement over time), energy.csv and simulate.json.\n"
      "A checkpoint is kept; --resume continues a killed run to the same final state.";
  def.options = {
      {"particles", "FILE", "particles.vtu from lungmps-voxelize", true},
      {"scene", "FILE", "scene JSON (schema_version 1)", true},
      StageOption::integer("max-steps", "N", "stop after N steps (checkpoint written; the run can be resumed)", nullptr, 1, 1000000000000L),
      StageOption::flag("resume", "continue from DIR/checkpoint.bin"),
      {"target-labels", "FILE[,..]",
       "end-state label map for target_surface loads (each label pulled to its own surface); several, "
       "comma-separated: the phases the target passes through in order, the last the end (a breathing cycle)",
       false},
      {"start-labels", "FILE",
       "start-state label map the particles came from: the target surfaces move from its surfaces (default: from the particles' lattice "
       "cells)",
       false},
      StageOption::flag("fixed-threads",
                        "every step on all --threads (default: the team size is chosen by measurement, one thread "
                        "where a busy machine makes the full team slower; the results are the same bits either way)"),
      {"target-displacement", "FILE",
       "displacement field (vector image, mm, LPS, on any grid; lungmps-register's displacement.mha) for prescribed_displacement "
       "constraints",
       false},
      {"alignment", "FILE",
       "each label's global map from start to end (lungmps-align's alignment.json), for target_surface's morph \"affine\" and "
       "growth's volume_ratio \"alignment\": the physics then carries only the residual",
       false},
      {"calibrate-to", "FILE", "end-state label map: scale every load by one factor so that each lung's SI extent matches it", false},
      StageOption::choice("pair-kernels", "ISA",
                          "build of mps_song's SIMD pair kernels: auto (the widest this CPU runs), avx512, avx2, base", "auto",
                          {"auto", "avx512", "avx2", "base"}),
      StageOption::flag(
          "parts", "print the registry's formulations, integrators, loads and constraints a scene may name (a Markdown table) and exit")};
  def.query_flags = {"parts"};
  def.query = [](StageContext&) { std::cout << solver::parts_table(); };
  def.run = [&](StageContext& ctx) {
    const std::string pp = ctx.arg("particles"), sp = ctx.arg("scene");
    set_pair_kernel_isa(ctx.text("pair-kernels"));
    ctx.add_input("particles", pp);
    ctx.add_input("scene", sp);
    // (the checkpoint identifies its run by these two hashes)
    const auto scene = read_scene_file(sp);
    write_json_atomic(ctx.output("scene.effective.json"), scene.effective);
    const auto ps = read_particles_vtu(pp);
    ctx.log.info("particles " + pp + ": " + std::to_string(ps.size()) + " at " + std::to_string(ps.spacing_mm) + " mm");
    for (const auto& m : scene.materials)
      if (m.ct_stiffness_exponent > 0 && m.ct_stiffness_optional && ps.hu.empty())
        ctx.log.info("materials." + m.name + ": the particles carry no HU (voxelized without --ct), so its tissue stays uniform");
    TargetSurfaces targets;
    if (ctx.has("start-labels") && !ctx.has("target-labels"))
      throw UsageError("--start-labels needs --target-labels (it only sets where the target surfaces start)");
    std::vector<std::string> target_files;
    if (ctx.has("target-labels")) {
      for (const auto& f : split_csv_line(ctx.arg("target-labels")))
        if (!f.empty()) target_files.push_back(f);
      if (target_files.empty()) throw UsageError("--target-labels: no file given");
      if (target_files.size() > 1 && !ctx.has("start-labels"))
        throw UsageError("--target-labels with " + std::to_string(target_files.size()) +
                         " phases needs --start-labels (where the cycle starts)");
      for (std::size_t m = 0; m < target_files.size(); ++m)
        ctx.add_input(target_files.size() == 1 ? std::string("target_labels") : "target_labels_" + std::to_string(m + 1), target_files[m]);
      if (ctx.has("start-labels")) ctx.add_input("start_labels", ctx.arg("start-labels"));
      auto maps = read_target_maps(target_files, ctx.arg_or("start-labels", ""));
      targets = build_target_surfaces(ps, pulled_labels(scene), std::move(maps), [&](const std::string& m) { ctx.log.info(m); });
    }
    nlohmann::json alignment = nullptr;
    if (ctx.has("alignment")) {
      if (targets.labels.empty()) throw UsageError("--alignment needs --target-labels (the maps carry the target surfaces)");
      ctx.add_input("alignment", ctx.arg("alignment"));
      alignment = carry_alignment(read_alignment(ctx.arg("alignment")), ctx.arg("alignment"), targets,
                                  [&](const std::string& m) { ctx.log.info(m); });
    }
    VectorVolume displacement;
    if (ctx.has("target-displacement")) {
      ctx.add_input("target_displacement", ctx.arg("target-displacement"));
      displacement = seg::read_vector(ctx.arg("target-displacement"));
    }
    double load_scale = 1;  // --calibrate-to (pipeline/calibration.hpp)
    nlohmann::json calibration = nullptr;
    // What the model finds wrong with the particles themselves (two at one place) names their file.
    auto make_simulation = [&] {
      try {
        auto sim = std::make_unique<Simulation>(ps, scene, targets.labels.empty() ? nullptr : &targets,
                                                displacement.data.empty() ? nullptr : &displacement);
        sim->thread_tuner().set_enabled(!ctx.has("fixed-threads"));
        return sim;
      } catch (const InputError& e) { throw InputError(pp + ": " + e.what()); }
    };
    if (ctx.has("calibrate-to")) {
      ctx.add_input("calibrate_to", ctx.arg("calibrate-to"));
      const auto c = calibrate_load_scale(make_simulation, ps, pp, seg::read_labels(ctx.arg("calibrate-to")), ctx.arg("calibrate-to"),
                                          scene, [&](const std::string& m) { ctx.log.info(m); });
      load_scale = c.load_scale;
      calibration = c.record;
    }
    const auto sim_ptr = make_simulation();
    Simulation& sim = *sim_ptr;
    sim.set_load_scale(load_scale);
    const auto unbalanced = unbalanced_loads(sim, sp, [&](const std::string& m) { ctx.log.warn(m); });
    ctx.log.info(setup_line(sim));

    RunRecord drv;
    drv.particles_sha = ctx.inputs[0]["sha256"];
    drv.scene_sha = ctx.inputs[1]["sha256"];
    const fs::path ckpt = ctx.output("checkpoint.bin");
    if (ctx.has("resume")) {
      if (!fs::exists(ckpt)) {
        ctx.log.warn("--resume: no checkpoint in " + ctx.out.string() + "; starting from the beginning");
      } else {
        const auto [bytes, trailer] = solver::unframe_checkpoint(read_bytes(ckpt), ckpt.string());
        sim.load(bytes);
        drv.from_json(nlohmann::json::parse(trailer));
        if (drv.particles_sha != ctx.inputs[0]["sha256"] || drv.scene_sha != ctx.inputs[1]["sha256"])
          throw UsageError("--resume: " + ckpt.string() + " belongs to other particles or another scene");
        ctx.log.info("resumed at step " + std::to_string(sim.state().step) + ", t " + std::to_string(sim.state().t) + " s");
      }
    }
    fs::create_directories(ctx.output("frames"));
    const long max_steps = ctx.has("max-steps") ? ctx.integer("max-steps") : -1;
    auto checkpoint = [&]() {
      const auto b = solver::frame_checkpoint(sim.save(), drv.to_json().dump());
      write_atomic(ckpt, [&](const std::string& t) {
        std::ofstream f(t, std::ios::binary);
        f.write(b.data(), std::streamsize(b.size()));
        if (!f) throw InputError(ckpt.string() + ": cannot write the checkpoint");
      });
    };
    RunHooks hooks;
    hooks.write_frame = [&](const std::string& name) {
      write_atomic(ctx.output(name), [&](const std::string& t) { write_state_vtu(t, sim, ps); });
    };
    hooks.write_series = [&](const std::string& text) { write_text_atomic(ctx.output("series.pvd"), text); };
    hooks.checkpoint = checkpoint;
    hooks.progress = [&](double f, const std::string& what) { ctx.log.progress(f, what); };
    hooks.warn = [&](const std::string& m) { ctx.log.warn(m); };
    hooks.debug = [&](const std::string& m) { ctx.log.debug(m); };
    RunDriver driver(sim, ps, drv, hooks);
    if (!driver.run(max_steps)) {
      ctx.log.info("stopped at --max-steps " + std::to_string(max_steps) + "; checkpoint written, continue with --resume");
      ctx.results = {{"status", "incomplete"}, {"step", sim.state().step}, {"t_s", sim.state().t}};
      return;
    }
    write_atomic(ctx.output("final.vtu"), [&](const std::string& t) { write_state_vtu(t, sim, ps); });
    write_text_atomic(ctx.output("markers.csv"), driver.markers_csv());
    write_text_atomic(ctx.output("tumor_trajectory.csv"), driver.trajectories_csv());
    write_text_atomic(ctx.output("energy.csv"), driver.energy_csv());
    for (const char* o : {"series.pvd", "final.vtu", "markers.csv", "tumor_trajectory.csv", "energy.csv", "scene.effective.json"})
      ctx.add_output(o);

    auto results = driver.results();
    results["unbalanced_loads"] = unbalanced;
    results["target_phases"] = target_files.size() > 1
                                   ? target_phase_rows(
                                         scene, target_files, [&](const std::string& f) { return fs::exists(ctx.out / f); },
                                         [&](const std::string& m) { ctx.log.warn(m); })
                                   : nlohmann::json(nullptr);
    results["calibration"] = calibration;
    results["alignment"] = alignment;
    ctx.results = results;
    ctx.log.info(std::to_string(sim.state().step) + " steps, " + std::to_string(results["particle_steps_per_s"].get<double>() / 1e6) +
                 " M particle-steps/s, max displacement " + std::to_string(results["max_displacement_mm"].get<double>()) + " mm");
  };
  return run_stage(def, argc, argv);
}
