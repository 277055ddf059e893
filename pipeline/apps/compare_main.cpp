// lungmps-compare: the simulated end state against the end-inspiration CT (labels, landmarks,
// measured marker trajectories): report.json, surfaces (.vtp) and plots (.svg/.png).
// The stage is thin: what it computes is library code with unit tests (pipeline/compare/compare_report:
// the labels, surfaces, landmarks, tumor, phases, markers and the deformation's exports;
// compare_ops: warping, pull-back fields, CT similarity; compare_stage: the landmark options, the
// run's costs, the drift verdict); here are the files.
#include <cmath>

#include "particles/error.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/compare/compare_ops.hpp"
#include "pipeline/compare/compare_report.hpp"
#include "pipeline/compare/compare_stage.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"
#include "pipeline/compare/surfaces.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/reorient.hpp"
#include "segmentation/rtstruct.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  StageDef def;
  def.name = "compare";
  def.summary = "compare a simulation with the end-inspiration CT: labels, surfaces, landmarks, tumor, fields";
  def.description =
      "Compares a simulated end state with the end-inspiration CT: volumes, Dice, surface distance, SI/RL/AP\n"
      "expansion of each lung (upper and lower part), tumor volume and centroid shift, landmark error with\n"
      "the no-motion baseline, marker RMSE against measured trajectories. Writes DIR/report.json,\n"
      "surfaces (surface_<start|simulated|end>_<label>.vtp) and plots (.svg, .png).";
  def.options = {
      {"initial", "FILE", "particles.vtu (the reference configuration)", true},
      {"final", "FILE", "final.vtu of lungmps-simulate", false},
      {"sim", "DIR", "a lungmps-simulate folder (final.vtu, markers.csv)", false},
      {"start-labels", "FILE", "label map of the start state (surfaces, warped labels, Dice)", false},
      {"end-labels", "FILE", "end-inspiration label map", false},
      {"landmarks", "FILE", "CSV name,x0,y0,z0,x1,y1,z1 (mm; start and end of the same tissue point)", false},
      StageOption::flag("landmarks-voxels", "the landmark CSV holds voxel indices: x0.. into --start-labels, x1.. into --end-labels"),
      {"landmarks-dirlab", "START,END",
       "DIR-Lab landmark files as they come (x y z, 1-based voxel indices, one file per phase), into --start-labels and --end-labels",
       false},
      {"trajectories", "FILE", "measured marker displacement: CSV time_s,marker,dx_mm,dy_mm,dz_mm", false},
      {"phase-landmarks", "F1,F2,..",
       "a run through phases (simulate --target-labels P1,..,PN): landmark pairs start -> phase k "
       "(CSV as --landmarks), one file per phase in the same order, judged at the frame of each phase",
       false},
      StageOption::flag(
          "frame-labels",
          "also the deformed start labels at every frame of --sim DIR (frames/deformed_labels_NNNNNN.nii.gz, on the end grid)"),
      StageOption::flag(
          "frame-ct",
          "also the deformed start CT at every frame of --sim DIR (frames/deformed_ct_NNNNNN.nii.gz, on the end grid; needs --start-ct)"),
      StageOption::integer("frame-step", "N",
                           "--frame-labels / --frame-ct: every N-th frame only, and the last (1: every frame; 2-4 s a frame on sample_ct)",
                           1, 1, 1000000),
      {"start-ct", "FILE|DIR",
       "the start CT: written deformed onto the end grid (deformed_start_ct.nii.gz, by the pull-back field; needs --start-labels)", false},
      StageOption::flag("allow-drift",
                        "keep the result of a run that drifted against its targets (a lung's centroid off its end labels' by more than "
                        "3 mm + 25 % of their shift, or the landmark error above no motion's), with a warning; without it such a run "
                        "exits 3 and writes nothing"),
      {"end-ct", "FILE|DIR",
       "the end CT: the deformed start CT against it inside the end lungs (NCC, mean |HU difference|, before and after)", false}};
  def.run = [&](StageContext& ctx) {
    const std::string ip = ctx.arg("initial");
    std::string fp = ctx.arg_or("final", "");
    const std::string simdir = ctx.arg_or("sim", "");
    if (fp.empty() && simdir.empty()) throw UsageError("give --final FILE or --sim DIR");
    if (fp.empty()) fp = (fs::path(simdir) / "final.vtu").string();
    ctx.add_input("initial", ip);
    ctx.add_input("final", fp);
    const auto ps = read_particles_vtu(ip);
    // A state of the run (final.vtu or a frame): its displacement field over the particles.
    auto state_field = [&](const std::string& path) {
      const auto st = read_points_vtu(path);
      if (st.x.size() != ps.size() || !st.arrays.count("displacement_mm"))
        throw InputError(path + ": does not match " + ip + " (" + std::to_string(st.x.size()) + " points for " + std::to_string(ps.size()) +
                         " particles, or no displacement_mm)");
      return DisplacementField(ps, st.arrays.at("displacement_mm"));
    };
    const DisplacementField field = state_field(fp);
    nlohmann::json rep = nlohmann::json::object();
    std::vector<std::string> plots;
    ReportSink sink;
    sink.text = [&](const std::string& f, const std::string& text) {
      write_text_atomic(ctx.output(f), text);
      ctx.add_output(f);
    };
    sink.plot = [&](const std::string& name, const std::string& svg) {
      for (auto& f : write_plot(ctx.out.string(), name, svg)) plots.push_back(f);
    };
    sink.surface = [&](const std::string& f, const Surface& m) {
      write_atomic(ctx.output(f), [&](const std::string& t) { write_surface_vtp(t, m); });
      ctx.add_output(f);
    };
    sink.input = [&](const std::string& key, const std::string& path) { ctx.add_input(key, path); };
    sink.info = [&](const std::string& m) { ctx.log.info(m); };
    sink.warn = [&](const std::string& m) { ctx.log.warn(m); };

    LabelVolume start, end, sim;
    const bool has_start = ctx.has("start-labels"), has_end = ctx.has("end-labels");
    if (ctx.has("start-ct") && !has_start) throw UsageError("--start-ct needs --start-labels (the pull-back field is built from them)");
    if (ctx.has("end-ct") && !(ctx.has("start-ct") && has_end))
      throw UsageError("--end-ct needs --start-ct and --end-labels (the deformed start CT, compared inside the end lungs)");
    if (has_start) {
      ctx.add_input("start_labels", ctx.arg("start-labels"));
      start = seg::read_labels(ctx.arg("start-labels"));
    }
    if (has_end) {
      ctx.add_input("end_labels", ctx.arg("end-labels"));
      end = seg::read_labels(ctx.arg("end-labels"));
    }
    if (has_start) {
      DeformationExport rq{start,
                           has_end ? &end : nullptr,
                           field,
                           ctx.arg("start-labels"),
                           ctx.arg_or("start-ct", ""),
                           ctx.arg_or("end-ct", ""),
                           {},
                           ctx.has("frame-labels"),
                           ctx.has("frame-ct"),
                           state_field};
      if (rq.frame_labels || rq.frame_ct) {
        if (simdir.empty())
          throw UsageError(std::string(rq.frame_labels ? "--frame-labels" : "--frame-ct") + " needs --sim DIR (its frames)");
        rq.frames = simulation_frames(fs::path(simdir) / "frames", std::size_t(ctx.integer("frame-step")));
        fs::create_directories(ctx.output("frames"));
      }
      ExportSink out;
      auto writer = [&](const std::string& f, auto write) {
        write_atomic(ctx.output(f), write);
        ctx.add_output(f);
      };
      // The .mha copies are for ParaView, which ignores an image's direction: identity direction.
      out.labels = [&](const std::string& f, const LabelVolume& v) {
        writer(f, [&](const std::string& t) { seg::write_labels(t, seg::is_metaimage(f) ? seg::identity_direction(v) : v); });
      };
      out.vector = [&](const std::string& f, const VectorVolume& v) { writer(f, [&](const std::string& t) { seg::write_vector(t, v); }); };
      out.ct = [&](const std::string& f, const CtVolume& v) { writer(f, [&](const std::string& t) { seg::write_ct(t, v); }); };
      out.rtstruct = [&](const std::string& f, const std::vector<seg::RtRoi>& rois, const seg::DicomSeriesRef& ref,
                         const std::string& label, const std::string& description) {
        writer(f, [&](const std::string& t) { seg::write_rtstruct(t, rois, ref, label, description); });
      };
      out.read_ct = [](const std::string& path, seg::CtReadInfo* info) { return seg::read_ct(path, "", info); };
      out.read_series_ref = [](const std::string& dir, const std::string& uid) { return seg::read_series_ref(dir, uid); };
      out.input = sink.input;
      out.progress = [&](double f, const std::string& what) { ctx.log.progress(f, what); };
      out.info = sink.info;
      sim = export_deformation(rep, rq, out);
    }

    // Volumes, overlap, expansion, per label; the surfaces.
    if (has_start) {
      report_labels(rep, start, sim, has_end ? &end : nullptr, ps.superior_z, sink);
      ctx.log.progress(0.5, "compare: surfaces");
      report_surfaces(rep, start, has_end ? &end : nullptr, field, sink);
    }

    // Landmarks.
    if (ctx.has("landmarks") || ctx.has("landmarks-dirlab")) {
      const auto pairs = landmark_pairs(ctx, has_start ? &start : nullptr, has_end ? &end : nullptr);
      report_landmarks(rep, pairs, field, has_start ? &start : nullptr, ctx.arg_or("landmarks", ctx.arg_or("landmarks-dirlab", "")), sink);
    }

    // The tumor's trajectory (simulate's tumor_trajectory.csv, without markers): its centroid shift
    // per axis over time, the seeds' Figs. 6 and 8 with the tumor as the marker, and the end CT's
    // tumor centroid shift at the end time where the end labels have a tumor.
    std::vector<std::array<double, 4>> tumor_track;  // time, centroid displacement x y z (mm)
    if (!simdir.empty() && fs::exists(fs::path(simdir) / "tumor_trajectory.csv"))
      tumor_track = report_tumor_track(rep, (fs::path(simdir) / "tumor_trajectory.csv").string(), sink);
    // A run through phases (simulate.json target_phases): at the frame of each phase, the tumor's
    // centroid (the start labels' plus the particles' centroid shift) against the phase's segmented
    // tumor, and the landmarks of that phase (--phase-landmarks); phases.csv and tumor_cycle.svg.
    if (!simdir.empty() && fs::exists(fs::path(simdir) / "simulate.json")) {
      const auto sj = read_json_file((fs::path(simdir) / "simulate.json").string());
      const auto& tp = sj["results"].contains("target_phases") ? sj["results"]["target_phases"] : nlohmann::json(nullptr);
      std::vector<std::string> lm_files;
      if (ctx.has("phase-landmarks")) {
        lm_files = split_csv_line(ctx.arg("phase-landmarks"));
        if (!tp.is_array())
          throw UsageError("--phase-landmarks: " + simdir + " is not a run through phases (simulate.json has no target_phases)");
        if (lm_files.size() != tp.size())
          throw UsageError("--phase-landmarks: " + std::to_string(lm_files.size()) + " files for " + std::to_string(tp.size()) + " phases");
      }
      if (tp.is_array())
        report_phases(
            rep, tp, simdir, has_start ? &start : nullptr, lm_files, tumor_track, state_field,
            [](const std::string& f) { return seg::read_labels(f); }, sink);
    }
    // Markers against measured trajectories.
    if (ctx.has("trajectories")) {
      if (simdir.empty()) throw UsageError("--trajectories needs --sim DIR (its markers.csv)");
      ctx.add_input("trajectories", ctx.arg("trajectories"));
      const MarkerSeries meas = read_marker_series_csv(ctx.arg("trajectories"), 2);
      const std::string simcsv = (fs::path(simdir) / "markers.csv").string();
      MarkerSeries simm = read_marker_series_csv(simcsv, 5, /*allow_empty=*/true);
      report_markers(rep, meas, std::move(simm), ctx.arg("trajectories"), simcsv, tumor_track, sink);
    }
    if (!simdir.empty()) report_stage_costs(rep, fs::path(simdir) / "simulate.json", ctx.log);
    for (const auto& p : plots) ctx.add_output(p);
    judge_drift(ctx, rep);
    write_json_atomic(ctx.output("report.json"), rep);
    ctx.add_output("report.json");
    ctx.results = rep;
  };
  return run_stage(def, argc, argv);
}
