// lungmps-compare: the simulated end state against the end-inspiration CT (labels, landmarks,
// measured marker trajectories): report.json, surfaces (.vtp) and plots (.svg/.png).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/interpolate.hpp"
#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/compare_ops.hpp"
#include "pipeline/csv.hpp"
#include "pipeline/landmark_analysis.hpp"
#include "pipeline/mesh_metrics.hpp"
#include "pipeline/stage.hpp"
#include "pipeline/surfaces.hpp"
#include "pipeline/svg_plot.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "segmentation/rtstruct.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

namespace {

std::string mm(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// A landmark with its depth below the start surface and the surface's outward normal there (the
// gradient of the start tissue's signed distance, by central differences over half a voxel), when
// that distance is known.
LandmarkSample landmark_sample(const Vec3d& start, const Vec3d& end, const Vec3d& predicted, const Volume<float>* sdf) {
  LandmarkSample ls;
  ls.start = start;
  ls.end = end;
  ls.predicted = predicted;
  if (!sdf) return ls;
  const auto& sp = sdf->grid.spacing;
  const double h = 0.5 * std::min({sp[0], sp[1], sp[2]});
  ls.depth_mm = std::max(0.0, -sample_trilinear(*sdf, start));
  for (std::size_t a = 0; a < 3; ++a) {
    Vec3d hi = start, lo = start;
    hi[a] += h;
    lo[a] -= h;
    ls.normal[a] = sample_trilinear(*sdf, hi) - sample_trilinear(*sdf, lo);
  }
  const double len = std::sqrt(ls.normal[0] * ls.normal[0] + ls.normal[1] * ls.normal[1] + ls.normal[2] * ls.normal[2]);
  if (len > 0)
    for (double& c : ls.normal) c /= len;
  ls.has_surface = true;
  return ls;
}

// The label at a point (nearest voxel; 0 outside the grid).
std::uint8_t label_at(const LabelVolume& v, const Vec3d& p) {
  std::size_t lin;
  return v.grid.nearest_voxel(p, &lin) ? v.data[lin] : 0;
}

// Predicted against true displacement of the landmarks, one colour per axis, and the identity.
std::string displacement_plot_svg(const std::vector<LandmarkSample>& samples) {
  std::vector<Series> ax;
  const char* names[3] = {"x (LR)", "y (AP)", "z (SI)"};
  const char* colours[3] = {"#1f77b4", "#2ca02c", "#d62728"};
  double lo = 0, hi = 0;
  for (std::size_t a = 0; a < 3; ++a) {
    Series sr;
    sr.label = names[a];
    sr.colour = colours[a];
    sr.points = true;
    for (const auto& q : samples) {
      sr.x.push_back(q.end[a] - q.start[a]);
      sr.y.push_back(q.predicted[a] - q.start[a]);
      lo = std::min({lo, sr.x.back(), sr.y.back()});
      hi = std::max({hi, sr.x.back(), sr.y.back()});
    }
    ax.push_back(sr);
  }
  Series id;
  id.label = "predicted = true";
  id.colour = "#555555";
  id.dashed = true;
  id.x = {lo, hi};
  id.y = {lo, hi};
  ax.push_back(id);
  return line_plot_svg("Landmark displacement per axis: predicted against true", "true displacement (mm)", "predicted displacement (mm)", ax);
}

// The analysis's headline figures, for the log.
std::string analysis_line(const nlohmann::json& an, double band_mm) {
  const auto& ev = an["mean_error_vector_mm"];
  std::string line = "landmarks: mean error vector (" + mm(ev[0]) + ", " + mm(ev[1]) + ", " + mm(ev[2]) + ") mm";
  if (an.contains("affine") && !an["affine"].is_null())
    line += "; the best affine fit of the true motion leaves " + mm(an["affine"]["true_motion_residual_mm"]) + " mm";
  if (an.contains("near_surface")) {
    const auto& ns = an["near_surface"];
    line += "; within " + mm(band_mm) + " mm of the start surface (" + std::to_string(std::size_t(ns["n"])) + " points) the true motion is " +
            mm(ns["true_normal_mm"]) + " mm normal and " + mm(ns["true_tangential_mm"]) + " mm tangential, the error " +
            mm(ns["error_normal_mm"]) + " and " + mm(ns["error_tangential_mm"]) + " mm";
  }
  return line;
}

nlohmann::json stats(std::vector<double> v) {
  if (v.empty()) return nullptr;
  double s = 0, s2 = 0;
  for (double x : v) { s += x; s2 += x * x; }
  const double n = double(v.size()), mean = s / n;
  std::sort(v.begin(), v.end());
  auto q = [&](double f) { return v[std::min(v.size() - 1, std::size_t(f * double(v.size() - 1) + 0.5))]; };
  return {{"n", v.size()}, {"mean", mean}, {"sd", std::sqrt(std::max(0.0, s2 / n - mean * mean))}, {"median", q(0.5)},
          {"p95", q(0.95)}, {"max", v.back()}};
}

}  // namespace

int main(int argc, char** argv) {
  StageDef def;
  def.name = "compare";
  def.summary = "compare a simulation with the end-inspiration CT: labels, surfaces, landmarks, tumor, fields";
  def.description =
      "Compares a simulated end state with the end-inspiration CT: volumes, Dice, surface distance, SI/RL/AP\n"
      "expansion of each lung (upper and lower part), tumor volume and centroid shift, landmark error with\n"
      "the no-motion baseline, marker RMSE against measured trajectories. Writes DIR/report.json,\n"
      "surfaces (surface_<start|simulated|end>_<label>.vtp) and plots (.svg, .png).";
  def.options = {{"initial", "FILE", "particles.vtu (the reference configuration)", true},
                 {"final", "FILE", "final.vtu of lungmps-simulate", false},
                 {"sim", "DIR", "a lungmps-simulate folder (final.vtu, markers.csv)", false},
                 {"start-labels", "FILE", "label map of the start state (surfaces, warped labels, Dice)", false},
                 {"end-labels", "FILE", "end-inspiration label map", false},
                 {"landmarks", "FILE", "CSV name,x0,y0,z0,x1,y1,z1 (mm; start and end of the same tissue point)", false},
                 {"landmarks-voxels", "", "the landmark CSV holds voxel indices: x0.. into --start-labels, x1.. into --end-labels", false},
                 {"landmarks-dirlab", "START,END", "DIR-Lab landmark files as they come (x y z, 1-based voxel indices, one file per phase), into --start-labels and --end-labels", false},
                 {"trajectories", "FILE", "measured marker displacement: CSV time_s,marker,dx_mm,dy_mm,dz_mm", false},
                 {"phase-landmarks", "F1,F2,..", "a run through phases (simulate --target-labels P1,..,PN): landmark pairs start -> phase k "
                                                 "(CSV as --landmarks), one file per phase in the same order, judged at the frame of each phase", false},
                 {"frame-labels", "", "also the deformed start labels at every frame of --sim DIR (frames/deformed_labels_NNNNNN.nii.gz, on the end grid)", false},
                 {"frame-ct", "", "also the deformed start CT at every frame of --sim DIR (frames/deformed_ct_NNNNNN.nii.gz, on the end grid; needs --start-ct)", false},
                 {"frame-step", "N", "--frame-labels / --frame-ct: every N-th frame only, and the last (default 1: every frame; 2-4 s a frame on sample_ct)", false},
                 {"start-ct", "FILE|DIR", "the start CT: written deformed onto the end grid (deformed_start_ct.nii.gz, by the pull-back field; needs --start-labels)", false},
                 {"end-ct", "FILE|DIR", "the end CT: the deformed start CT against it inside the end lungs (NCC, mean |HU difference|, before and after)", false}};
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
        throw InputError(path + ": does not match " + ip + " (" + std::to_string(st.x.size()) + " points for " +
                         std::to_string(ps.size()) + " particles, or no displacement_mm)");
      return DisplacementField(ps, st.arrays.at("displacement_mm"));
    };
    const DisplacementField field = state_field(fp);
    nlohmann::json rep = nlohmann::json::object();
    std::vector<std::string> plots;

    LabelVolume start, end, sim;
    const bool has_start = ctx.has("start-labels"), has_end = ctx.has("end-labels");
    if (ctx.has("start-ct") && !has_start) throw UsageError("--start-ct needs --start-labels (the pull-back field is built from them)");
    if (ctx.has("end-ct") && !(ctx.has("start-ct") && has_end))
      throw UsageError("--end-ct needs --start-ct and --end-labels (the deformed start CT, compared inside the end lungs)");
    if (has_start) { ctx.add_input("start_labels", ctx.arg("start-labels")); start = seg::read_labels(ctx.arg("start-labels")); }
    if (has_end) { ctx.add_input("end_labels", ctx.arg("end-labels")); end = seg::read_labels(ctx.arg("end-labels")); }
    if (has_start) {
      // What a user takes to other tools: the deformed start labels on the end grid (NIfTI, and a
      // MetaImage copy that ParaView opens in place), and the forward field on the start grid: the
      // tissue at start voxel x goes to x + u(x) (mm, LPS), defined where displacement_forward_mask is 1.
      // The deformed labels are pulled back (each end voxel takes the start label where its field
      // lands: no holes, the volume the moved surface encloses), and pushed forward where the
      // pull-back is not defined; the pull-back field serves plastimatch warp --xf and ITK.
      ctx.log.progress(0.0, "compare: warping the start labels and the pull-back field");
      const auto deformation = deform_labels(start, has_end ? end.grid : start.grid, field);
      const VectorVolume& back = deformation.back;
      const LabelVolume& back_defined = deformation.back_defined;
      sim = deformation.labels;
      write_atomic(ctx.output("displacement_forward_mm.mha"), [&](const std::string& t) { seg::write_vector(t, deformation.forward); });
      write_atomic(ctx.output("displacement_forward_mask.nii.gz"),
                   [&](const std::string& t) { seg::write_labels(t, deformation.forward_defined); });
      ctx.add_output("displacement_forward_mm.mha");
      ctx.add_output("displacement_forward_mask.nii.gz");
      CtVolume ct0;  // the start CT, when given
      if (ctx.has("frame-ct") && !ctx.has("start-ct")) throw UsageError("--frame-ct needs --start-ct (the CT to deform)");
      if (ctx.has("start-ct")) {
        ctx.log.progress(0.4, "compare: the deformed start CT");
        ctx.add_input("start_ct", ctx.arg("start-ct"));
        seg::CtReadInfo info;
        ct0 = seg::read_ct(ctx.arg("start-ct"), "", &info);
        if (info.kind == "dicom") {
          // The start CT is a DICOM series: the lungs and tumor at the start and at the simulated
          // end state as RT Structure Sets that reference it (its slices, Frame of Reference and
          // study), for a planning system; contours on the series' own slices (the deformed labels
          // taken onto the start grid), ROIs named as TG-263 does.
          ctx.log.progress(0.3, "compare: RTSTRUCTs of the start and simulated state");
          const auto ref = seg::read_series_ref(ctx.arg("start-ct"), info.series_uid);
          const LabelVolume sim_on_start = seg::resample_nearest(sim, start.grid);
          auto rois_of = [&](const LabelVolume& v) {
            std::vector<seg::RtRoi> rois;
            const std::pair<std::uint8_t, const char*> names[] = {{label::right_lung, "Lung_R"}, {label::left_lung, "Lung_L"}, {label::tumor, "GTV"}};
            for (const auto& [l, name] : names) {
              seg::RtRoi r;
              r.number = int(l);
              r.name = name;
              r.contours = seg::label_contours(v, l);
              if (!r.contours.empty()) rois.push_back(std::move(r));
            }
            return rois;
          };
          if (!(start.grid.size == ct0.grid.size))
            throw InputError(ctx.arg("start-labels") + ": not on the grid of the start CT " + ctx.arg("start-ct") + " (the RTSTRUCT's slices)");
          const std::pair<const char*, const LabelVolume*> sets[] = {{"rtstruct_start.dcm", &start}, {"rtstruct_simulated.dcm", &sim_on_start}};
          for (const auto& [file, v] : sets) {
            const bool is_start = std::string(file) == "rtstruct_start.dcm";
            const auto rois = rois_of(*v);
            write_atomic(ctx.output(file), [&](const std::string& t) {
              seg::write_rtstruct(t, rois, ref, is_start ? "lungmps start" : "lungmps sim",
                                  is_start ? "lungmps: lungs and tumor at the start (segmented)"
                                           : "lungmps: lungs and tumor at the simulated end state");
            });
            ctx.add_output(file);
          }
          ctx.log.info("RTSTRUCTs referencing series " + ref.series_uid + " (" + std::to_string(ref.slices.size()) +
                       " slices): rtstruct_start.dcm, rtstruct_simulated.dcm");
        }
        const CtVolume warped = pull_ct_back(ct0, back, back_defined);
        write_atomic(ctx.output("deformed_start_ct.nii.gz"), [&](const std::string& t) { seg::write_ct(t, warped); });
        ctx.add_output("deformed_start_ct.nii.gz");
        if (ctx.has("end-ct")) {
          ctx.add_input("end_ct", ctx.arg("end-ct"));
          const CtVolume ct1 = seg::read_ct(ctx.arg("end-ct"));
          if (!(ct1.grid.size == warped.grid.size))
            throw InputError(ctx.arg("end-ct") + ": its grid (" + std::to_string(ct1.grid.size[0]) + " x " + std::to_string(ct1.grid.size[1]) +
                             " x " + std::to_string(ct1.grid.size[2]) + ") is not the end labels' grid");
          // Before: the start CT where it lies on the end grid (no motion); after: deformed.
          const CtVolume unmoved = pull_ct_back(ct0, VectorVolume(ct1.grid, {0.f, 0.f, 0.f}), LabelVolume(ct1.grid));
          const auto before = ct_similarity(unmoved, ct1, end), after = ct_similarity(warped, ct1, end);
          rep["ct_similarity"] = {{"region", "the end labels' lungs (1, 2)"}, {"voxels", after.n},
                                  {"ncc_before", before.ncc}, {"ncc_after", after.ncc},
                                  {"mean_abs_hu_difference_before", before.mean_abs}, {"mean_abs_hu_difference_after", after.mean_abs}};
          ctx.log.info("the start CT against the end CT inside the end lungs: NCC " + mm(before.ncc) + " -> " + mm(after.ncc) +
                       " deformed, mean |HU difference| " + mm(before.mean_abs) + " -> " + mm(after.mean_abs));
        }
      }
      for (const char* f : {"deformed_start_labels.nii.gz", "deformed_start_labels.mha"}) {
        write_atomic(ctx.output(f), [&](const std::string& t) { seg::write_labels(t, sim); });
        ctx.add_output(f);
      }
      if (ctx.has("frame-labels") || ctx.has("frame-ct")) {
        // The same for every frame the simulation wrote (frame_NNNNNN.vtu, in order).
        if (simdir.empty()) throw UsageError(std::string(ctx.has("frame-labels") ? "--frame-labels" : "--frame-ct") + " needs --sim DIR (its frames)");
        std::vector<fs::path> frames;
        for (const auto& e : fs::directory_iterator(fs::path(simdir) / "frames"))
          if (e.path().extension() == ".vtu" && e.path().filename().string().rfind("frame_", 0) == 0) frames.push_back(e.path());
        std::sort(frames.begin(), frames.end());
        if (ctx.has("frame-step")) {
          const double step = parse_number_list("frame-step", ctx.arg("frame-step"), 1)[0];
          if (step < 1 || step != std::floor(step)) throw UsageError("--frame-step: give a whole number of frames (1 or more)");
          std::vector<fs::path> every;
          for (std::size_t f = 0; f < frames.size(); f += std::size_t(step)) every.push_back(frames[f]);
          if (!frames.empty() && every.back() != frames.back()) every.push_back(frames.back());
          frames.swap(every);
        }
        fs::create_directories(ctx.output("frames"));
        for (std::size_t f = 0; f < frames.size(); ++f) {
          ctx.log.progress(0.1 * double(f) / double(frames.size()), "compare: deformed labels / CT of frame " + std::to_string(f + 1) + "/" +
                                                                        std::to_string(frames.size()));
          const Deformation df = deform_labels(start, sim.grid, state_field(frames[f].string()));
          const std::string number = frames[f].stem().string().substr(6);
          if (ctx.has("frame-labels")) {
            const std::string name = "frames/deformed_labels_" + number + ".nii.gz";
            write_atomic(ctx.output(name), [&](const std::string& t) { seg::write_labels(t, df.labels); });
            ctx.add_output(name);
          }
          if (ctx.has("frame-ct")) {
            // Each frame's CT by its own pull-back field, as deformed_start_ct.nii.gz is by the end state's.
            const std::string name = "frames/deformed_ct_" + number + ".nii.gz";
            const CtVolume cf = pull_ct_back(ct0, df.back, df.back_defined);
            write_atomic(ctx.output(name), [&](const std::string& t) { seg::write_ct(t, cf); });
            ctx.add_output(name);
          }
        }
        ctx.log.info(std::string("deformed ") + (ctx.has("frame-labels") ? "labels" : "") +
                     (ctx.has("frame-labels") && ctx.has("frame-ct") ? " and " : "") + (ctx.has("frame-ct") ? "CT" : "") + " of " +
                     std::to_string(frames.size()) + " frames in " + ctx.output("frames").string());
      }
      write_atomic(ctx.output("displacement_pullback_mm.mha"), [&](const std::string& t) { seg::write_vector(t, back); });
      write_atomic(ctx.output("displacement_pullback_mask.nii.gz"), [&](const std::string& t) { seg::write_labels(t, back_defined); });
      ctx.add_output("displacement_pullback_mm.mha");
      ctx.add_output("displacement_pullback_mask.nii.gz");
    }

    // Volumes, overlap, expansion, per label.
    if (has_start) {
      nlohmann::json per = nlohmann::json::object();
      const LabelVolume start_on_end = has_end ? seg::resample_nearest(start, end.grid) : LabelVolume();
      for (std::uint8_t l : {label::right_lung, label::left_lung, label::tumor}) {
        const auto s0 = seg::label_stats(start, l);
        if (!s0.voxels) continue;
        const auto s1 = seg::label_stats(sim, std::uint8_t(l));
        nlohmann::json j = {{"volume_start_ml", s0.volume_ml}, {"volume_simulated_ml", s1.volume_ml},
                            {"extent_start", extent_json(extent(start, std::uint8_t(l), ps.superior_z))},
                            {"extent_simulated", extent_json(extent(sim, std::uint8_t(l), ps.superior_z))},
                            {"centroid_start_mm", s0.centroid_mm}, {"centroid_simulated_mm", s1.centroid_mm}};
        if (has_end) {
          const auto s2 = seg::label_stats(end, std::uint8_t(l));
          j["volume_end_ml"] = s2.volume_ml;
          j["centroid_end_mm"] = s2.centroid_mm;
          j["extent_end"] = extent_json(extent(end, std::uint8_t(l), ps.superior_z));
          // The rigid part of the motion: the simulated centroid against the end labels'. A drive
          // whose pulls do not balance slides the whole body (Learn2Reg at 6 mm once slid 15 mm).
          if (s2.voxels && s1.voxels) {
            const double ec = std::sqrt(std::pow(s1.centroid_mm[0] - s2.centroid_mm[0], 2) + std::pow(s1.centroid_mm[1] - s2.centroid_mm[1], 2) +
                                        std::pow(s1.centroid_mm[2] - s2.centroid_mm[2], 2));
            const double shift = std::sqrt(std::pow(s2.centroid_mm[0] - s0.centroid_mm[0], 2) + std::pow(s2.centroid_mm[1] - s0.centroid_mm[1], 2) +
                                           std::pow(s2.centroid_mm[2] - s0.centroid_mm[2], 2));
            j["centroid_error_mm"] = ec;
            if (l != 4 && ec > 2.0 + 0.2 * shift)
              ctx.log.warn(std::string(seg::label_name(std::uint8_t(l))) + ": the simulated centroid lies " + mm(ec) + " mm from the end labels' (which moved " +
                           mm(shift) + " mm): the body as a whole did not follow its targets (an unbalanced drive, tissue left behind or cut)");
          }
          if (s2.voxels) {
            j["dice_simulated_vs_end"] = seg::dice(sim, std::uint8_t(l), end, std::uint8_t(l));
            j["dice_start_vs_end"] = seg::dice(start_on_end, std::uint8_t(l), end, std::uint8_t(l));
          }
        }
        per[seg::label_name(std::uint8_t(l))] = j;
      }
      rep["labels"] = per;
      if (per.contains("tumor")) {
        auto& t = per["tumor"];
        const Vec3d c0 = t["centroid_start_mm"], c1 = t["centroid_simulated_mm"];
        nlohmann::json tj = {{"volume_change_simulated", t["volume_simulated_ml"].get<double>() / t["volume_start_ml"].get<double>() - 1},
                             {"centroid_shift_simulated_mm", {c1[0] - c0[0], c1[1] - c0[1], c1[2] - c0[2]}}};
        if (t.contains("centroid_end_mm")) {
          const Vec3d c2 = t["centroid_end_mm"];
          const Vec3d err{c1[0] - c2[0], c1[1] - c2[1], c1[2] - c2[2]};
          tj["centroid_shift_end_mm"] = {c2[0] - c0[0], c2[1] - c0[1], c2[2] - c0[2]};
          tj["centroid_error_mm"] = err;
          tj["centroid_error_norm_mm"] = std::sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]);
          tj["volume_change_end"] = t["volume_end_ml"].get<double>() / t["volume_start_ml"].get<double>() - 1;
        }
        rep["tumor"] = tj;
      }
      // Surfaces: start, the same mesh moved, and the end CT; SI/AP/LR displacement and the signed
      // distance to the end surface on each point. The surface distance is measured between the
      // meshes (moved start against end, both ways), not between label maps.
      ctx.log.progress(0.5, "compare: surfaces");
      std::vector<double> px, pz, pu;
      for (std::uint8_t l : {label::right_lung, label::left_lung, label::tumor}) {
        auto s = label_surface(start, l);
        if (s.x.empty()) continue;
        const std::string name = seg::label_name(std::uint8_t(l));
        Surface moved = s;
        const std::size_t nv = s.x.size();
        std::vector<double> lr(nv), ap(nv), si(nv), dist(nv, 0), supported(nv, 1);
        // A vertex with no particle within the field's support (the mesh is smoothed over the
        // label map's staircase; tissue voxelize left out) takes the field extended from the
        // nearest particles, and is counted.
        std::size_t unsupported = 0, lost = 0;
        double farthest = 0;
        for (std::size_t q = 0; q < nv; ++q) {
          Vec3d d{0, 0, 0};
          if (!field.at({s.x[q], s.y[q], s.z[q]}, &d)) {
            double near = 0;
            supported[q] = 0;
            ++unsupported;
            if (field.extrapolate({s.x[q], s.y[q], s.z[q]}, 50.0, &d, &near)) farthest = std::max(farthest, near);
            else { d = {0, 0, 0}; ++lost; }
          }
          moved.x[q] += d[0];
          moved.y[q] += d[1];
          moved.z[q] += d[2];
          lr[q] = d[0];
          ap[q] = d[1];
          si[q] = d[2];
          if (l != 4) { px.push_back(s.x[q]); pz.push_back(s.z[q]); pu.push_back(d[2]); }
        }
        if (unsupported)
          ctx.log.warn(name + ": " + std::to_string(unsupported) + " of " + std::to_string(nv) +
                       " surface vertices have no particle within " + mm(field.radius_mm()) +
                       " mm; their motion is extended from particles up to " + mm(farthest) + " mm away" +
                       (lost ? " (" + std::to_string(lost) + " farther than 50 mm keep zero)" : std::string()) +
                       " (point array supported = 0 in surface_simulated_" + name + ".vtp)");
        nlohmann::json sj = {{"volume_start_mesh_ml", mesh_volume_ml(s)}, {"volume_simulated_mesh_ml", mesh_volume_ml(moved)},
                             {"unsupported_vertices", {{"count", unsupported}, {"of", nv}, {"beyond_50_mm", lost},
                                                       {"max_distance_to_particle_mm", farthest}}}};
        moved.arrays = {{"lr_displacement_mm", lr}, {"ap_displacement_mm", ap}, {"si_displacement_mm", si}, {"supported", supported}};
        Surface e;
        if (has_end) e = label_surface(end, std::uint8_t(l));
        if (!e.x.empty()) {
          // Signed: negative where the moved vertex lies inside the end label.
          dist = distance_to_mesh(moved, e);
          for (std::size_t q = 0; q < nv; ++q)
            if (label_at(end, {moved.x[q], moved.y[q], moved.z[q]}) == l) dist[q] = -dist[q];
          moved.arrays.push_back({"distance_to_end_surface_mm", dist});
          std::vector<double> both = distance_to_mesh(e, moved);
          for (double v : dist) both.push_back(std::fabs(v));
          sj["surface_distance_mm"] = stats(both);
          sj["volume_end_mesh_ml"] = mesh_volume_ml(e);
          write_atomic(ctx.output("surface_end_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, e); });
          ctx.add_output("surface_end_" + name + ".vtp");
        }
        write_atomic(ctx.output("surface_start_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, s); });
        write_atomic(ctx.output("surface_simulated_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, moved); });
        ctx.add_output("surface_start_" + name + ".vtp");
        ctx.add_output("surface_simulated_" + name + ".vtp");
        if (rep["labels"].contains(name)) rep["labels"][name].update(sj);
      }
      if (!px.empty())
        for (auto& f : write_plot(ctx.out.string(), "si_displacement_surface",
                                  scatter_colour_svg("SI displacement over the lung surface (coronal view, start positions)",
                                                     "x (mm, patient left +)", "z (mm, superior +)", px, pz, pu, "u_SI (mm)")))
          plots.push_back(f);
    }

    // Landmarks.
    if (ctx.has("landmarks") && ctx.has("landmarks-dirlab")) throw UsageError("--landmarks and --landmarks-dirlab exclude each other");
    if (ctx.has("landmarks") || ctx.has("landmarks-dirlab")) {
      std::vector<PointPair> pairs;
      if (ctx.has("landmarks-dirlab")) {
        const std::string& v = ctx.arg("landmarks-dirlab");
        const auto comma = v.find(',');
        if (comma == std::string::npos || v.find(',', comma + 1) != std::string::npos)
          throw UsageError("--landmarks-dirlab " + v + ": give two files, START,END");
        ctx.add_input("landmarks_start", v.substr(0, comma));
        ctx.add_input("landmarks_end", v.substr(comma + 1));
        pairs = read_dirlab_pairs(v.substr(0, comma), v.substr(comma + 1));
      } else {
        ctx.add_input("landmarks", ctx.arg("landmarks"));
        pairs = read_point_pairs_csv(ctx.arg("landmarks"));
      }
      // Voxel indices (--landmarks-voxels, or DIR-Lab's files, 0-based once read) through each
      // label map's own index-to-physical transform.
      if (ctx.has("landmarks-voxels") || ctx.has("landmarks-dirlab")) {
        if (!has_start || !has_end)
          throw UsageError(std::string(ctx.has("landmarks-dirlab") ? "--landmarks-dirlab" : "--landmarks-voxels") +
                           " needs --start-labels and --end-labels (their index-to-physical transforms)");
        for (auto& p : pairs) {
          p.a = start.grid.to_physical(p.a[0], p.a[1], p.a[2]);
          p.b = end.grid.to_physical(p.b[0], p.b[1], p.b[2]);
        }
      }
      std::vector<double> err, base;
      std::vector<LandmarkSample> samples;
      // Depth below the start surface and its normal, from the signed distance of the start labels'
      // tissue (voxelize's default kept labels: all but the airways): where each point lies against
      // what the drive is given.
      Volume<float> tissue_sdf;
      if (has_start) {
        LabelVolume tissue(start.grid);
        for (std::size_t v = 0; v < start.data.size(); ++v) tissue.data[v] = kept_label(start.data[v], {});
        tissue_sdf = seg::surface_signed_distance_mm(tissue);
      }
      std::size_t outside = 0, outside_tissue = 0;
      std::string rows = "name,x0_mm,y0_mm,z0_mm,x1_mm,y1_mm,z1_mm,predicted_x_mm,predicted_y_mm,predicted_z_mm,error_mm,no_motion_mm\n";
      for (const auto& p : pairs) {
        Vec3d d;
        // A point outside the start labels' tissue is still scored (by the particles' field).
        if (has_start && sample_trilinear(tissue_sdf, p.a) > 0) ++outside_tissue;
        if (!field.at(p.a, &d)) { ++outside; continue; }
        const Vec3d q{p.a[0] + d[0], p.a[1] + d[1], p.a[2] + d[2]};
        const double e = std::sqrt(std::pow(q[0] - p.b[0], 2) + std::pow(q[1] - p.b[1], 2) + std::pow(q[2] - p.b[2], 2));
        const double b = std::sqrt(std::pow(p.a[0] - p.b[0], 2) + std::pow(p.a[1] - p.b[1], 2) + std::pow(p.a[2] - p.b[2], 2));
        err.push_back(e);
        base.push_back(b);
        samples.push_back(landmark_sample(p.a, p.b, q, has_start ? &tissue_sdf : nullptr));
        char row[512];
        std::snprintf(row, sizeof row, "%s,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.4f,%.4f\n", p.name.c_str(), p.a[0], p.a[1], p.a[2],
                      p.b[0], p.b[1], p.b[2], q[0], q[1], q[2], e, b);
        rows += row;
      }
      if (err.empty()) throw InputError(ctx.arg_or("landmarks", ctx.arg_or("landmarks-dirlab", "")) + ": no landmark lies inside the particle set");
      write_text_atomic(ctx.output("landmark_errors.csv"), rows);
      ctx.add_output("landmark_errors.csv");
      rep["landmarks"] = {{"error_mm", stats(err)}, {"no_motion_mm", stats(base)}, {"outside_particles", outside}};
      if (has_start) rep["landmarks"]["outside_start_tissue"] = outside_tissue;
      const double band = has_start ? 2 * std::max({start.grid.spacing[0], start.grid.spacing[1], start.grid.spacing[2]}) : 0;
      rep["landmarks"]["analysis"] = analyse_landmarks(samples, band, 5.0);
      if (has_start) {
        // Per label of the start labels at each point, when the points lie in more than one.
        std::map<std::uint8_t, std::vector<LandmarkSample>> by;
        for (const auto& q : samples) by[label_at(start, q.start)].push_back(q);
        by.erase(0);
        if (by.size() > 1) {
          nlohmann::json per = nlohmann::json::object();
          for (const auto& [l, v] : by)
            if (v.size() >= 12) per[seg::label_name(l)] = analyse_landmarks(v, band, 5.0);
          rep["landmarks"]["analysis_by_label"] = per;
        }
      }
      for (auto& f : write_plot(ctx.out.string(), "landmark_displacement", displacement_plot_svg(samples))) plots.push_back(f);
      ctx.log.info(analysis_line(rep["landmarks"]["analysis"], band));
      const double m = rep["landmarks"]["error_mm"]["mean"], b = rep["landmarks"]["no_motion_mm"]["mean"];
      for (auto& f : write_plot(ctx.out.string(), "landmark_errors",
                                histogram_svg("Landmark error (" + std::to_string(err.size()) + " points)", "error (mm)", err, 30,
                                              {{"mean", m}, {"no-motion mean", b}})))
        plots.push_back(f);
      ctx.log.info("landmarks: mean error " + std::to_string(m) + " mm (no motion " + std::to_string(b) + " mm), " +
                   std::to_string(outside) + " outside the particles" +
                   (has_start ? ", " + std::to_string(outside_tissue) + " outside the start labels' tissue" : std::string()));
    }

    // The tumor's trajectory (simulate's tumor_trajectory.csv, without markers): its centroid shift
    // per axis over time, the seeds' Figs. 6 and 8 with the tumor as the marker, and the end CT's
    // tumor centroid shift at the end time where the end labels have a tumor.
    std::vector<std::array<double, 4>> tumor_track;  // time, centroid displacement x y z (mm)
    if (!simdir.empty() && fs::exists(fs::path(simdir) / "tumor_trajectory.csv")) {
      const std::string tp = (fs::path(simdir) / "tumor_trajectory.csv").string();
      std::ifstream f(tp);
      std::string line;
      std::getline(f, line);
      const char* axes[] = {"LR (x)", "AP (y)", "SI (z)"};
      const char* cols[] = {"#1f77b4", "#2ca02c", "#d62728"};
      std::vector<Series> series;
      for (int a = 0; a < 3; ++a) series.push_back({std::string("tumor ") + axes[a], {}, {}, cols[a], false, false, {}});
      double tmax = 0;
      while (std::getline(f, line)) {
        if (line.find(",tumor,") == std::string::npos) continue;
        const auto v = split_csv_line(line);
        if (v.size() < 12) throw InputError(tp + ": a row has " + std::to_string(v.size()) + " fields, 12 expected");
        const double t = std::stod(v[0]);
        tmax = std::max(tmax, t);
        tumor_track.push_back({t, std::stod(v[6]), std::stod(v[7]), std::stod(v[8])});
        for (int a = 0; a < 3; ++a) {
          series[std::size_t(a)].x.push_back(t);
          series[std::size_t(a)].y.push_back(std::stod(v[6 + std::size_t(a)]));
        }
      }
      if (!series[0].x.empty()) {
        if (rep.contains("tumor") && rep["tumor"].contains("centroid_shift_end_mm"))
          for (int a = 0; a < 3; ++a)
            series.push_back({std::string("end CT ") + axes[a], {tmax}, {rep["tumor"]["centroid_shift_end_mm"][std::size_t(a)].get<double>()},
                              cols[a], true, true, {}});
        for (auto& pf : write_plot(ctx.out.string(), "tumor_trajectory",
                                   line_plot_svg("Tumor centroid displacement over time (tumor_trajectory.csv)", "time (s)",
                                                 "centroid displacement (mm)", series)))
          plots.push_back(pf);
      }
    }
    // A run through phases (simulate.json target_phases): at the frame of each phase, the tumor's
    // centroid (the start labels' plus the particles' centroid shift) against the phase's segmented
    // tumor, and the landmarks of that phase (--phase-landmarks); phases.csv and tumor_cycle.svg.
    if (!simdir.empty() && fs::exists(fs::path(simdir) / "simulate.json")) {
      const auto sj = read_json_file((fs::path(simdir) / "simulate.json").string());
      const auto& tp = sj["results"].contains("target_phases") ? sj["results"]["target_phases"] : nlohmann::json(nullptr);
      std::vector<std::string> lm_files;
      if (ctx.has("phase-landmarks")) {
        lm_files = split_csv_line(ctx.arg("phase-landmarks"));
        if (!tp.is_array()) throw UsageError("--phase-landmarks: " + simdir + " is not a run through phases (simulate.json has no target_phases)");
        if (lm_files.size() != tp.size())
          throw UsageError("--phase-landmarks: " + std::to_string(lm_files.size()) + " files for " + std::to_string(tp.size()) + " phases");
      }
      if (tp.is_array()) {
        if (!has_start) throw UsageError(simdir + " ran through phases: give --start-labels (the phases' tumors are judged against its)");
        const auto c0 = seg::label_stats(start, label::tumor);
        std::string csv = "phase,time_s,labels,tumor_shift_simulated_x_mm,tumor_shift_simulated_y_mm,tumor_shift_simulated_z_mm,"
                          "tumor_shift_segmented_x_mm,tumor_shift_segmented_y_mm,tumor_shift_segmented_z_mm,tumor_error_mm,landmarks,landmark_error_mm,no_motion_mm\n";
        nlohmann::json rows = nlohmann::json::array();
        Series sim_si{"simulated SI (z)", {}, {}, "#d62728", false, false, {}}, sim_ap{"simulated AP (y)", {}, {}, "#2ca02c", false, false, {}};
        Series seg_si{"phases' tumor SI (z)", {}, {}, "#d62728", true, true, {}}, seg_ap{"phases' tumor AP (y)", {}, {}, "#2ca02c", true, true, {}};
        for (const auto& r : tumor_track) {
          sim_si.x.push_back(r[0]), sim_si.y.push_back(r[3]);
          sim_ap.x.push_back(r[0]), sim_ap.y.push_back(r[2]);
        }
        std::vector<double> tumor_err;
        std::vector<Vec3d> seg_path{{0, 0, 0}};  // the phases' segmented tumor centroids, from the start's
        for (std::size_t k = 0; k < tp.size(); ++k) {
          const auto& ph = tp[k];
          if (ph["time_s"].is_null()) throw InputError(simdir + "/simulate.json: target phase " + std::to_string(k + 1) + " was not reached");
          const double t = ph["time_s"].get<double>();
          const std::string lf = ph["labels"].get<std::string>();
          ctx.add_input("phase_labels_" + std::to_string(k + 1), lf);
          const auto seg_k = seg::label_stats(seg::read_labels(lf), label::tumor);
          nlohmann::json row = {{"phase", k + 1}, {"time_s", t}, {"labels", lf}};
          std::string cells;
          char b[256];
          if (c0.voxels && seg_k.voxels && !tumor_track.empty()) {
            const Vec3d sim_shift = track_at(tumor_track, t);
            Vec3d seg_shift;
            double e2 = 0;
            for (int a = 0; a < 3; ++a) {
              seg_shift[std::size_t(a)] = seg_k.centroid_mm[std::size_t(a)] - c0.centroid_mm[std::size_t(a)];
              e2 += std::pow(sim_shift[std::size_t(a)] - seg_shift[std::size_t(a)], 2);
            }
            tumor_err.push_back(std::sqrt(e2));
            row["tumor_shift_simulated_mm"] = sim_shift;
            row["tumor_shift_segmented_mm"] = seg_shift;
            row["tumor_error_mm"] = std::sqrt(e2);
            std::snprintf(b, sizeof b, "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f", sim_shift[0], sim_shift[1], sim_shift[2], seg_shift[0], seg_shift[1],
                          seg_shift[2], std::sqrt(e2));
            cells = b;
            seg_path.push_back(seg_shift);
            seg_si.x.push_back(t), seg_si.y.push_back(seg_shift[2]);
            seg_ap.x.push_back(t), seg_ap.y.push_back(seg_shift[1]);
          } else {
            cells = ",,,,,,";
          }
          if (!lm_files.empty()) {
            if (!ph.contains("frame")) throw InputError(simdir + "/simulate.json: target phase " + std::to_string(k + 1) + " has no frame");
            ctx.add_input("phase_landmarks_" + std::to_string(k + 1), lm_files[k]);
            const DisplacementField fk = state_field((fs::path(simdir) / ph["frame"].get<std::string>()).string());
            std::vector<double> err, base;
            for (const auto& p : read_point_pairs_csv(lm_files[k])) {
              Vec3d d;
              if (!fk.at(p.a, &d)) continue;
              double e = 0, n = 0;
              for (int a = 0; a < 3; ++a) {
                e += std::pow(p.a[std::size_t(a)] + d[std::size_t(a)] - p.b[std::size_t(a)], 2);
                n += std::pow(p.a[std::size_t(a)] - p.b[std::size_t(a)], 2);
              }
              err.push_back(std::sqrt(e));
              base.push_back(std::sqrt(n));
            }
            if (err.empty()) throw InputError(lm_files[k] + ": no landmark lies inside the particle set");
            row["landmarks"] = {{"error_mm", stats(err)}, {"no_motion_mm", stats(base)}};
            std::snprintf(b, sizeof b, ",%zu,%.3f,%.3f", err.size(), row["landmarks"]["error_mm"]["mean"].get<double>(),
                          row["landmarks"]["no_motion_mm"]["mean"].get<double>());
            cells += b;
          } else {
            cells += ",,,";
          }
          std::snprintf(b, sizeof b, "%zu,%.4f,", k + 1, t);
          csv += b + lf + "," + cells + "\n";
          rows.push_back(row);
        }
        write_text_atomic(ctx.output("phases.csv"), csv);
        ctx.add_output("phases.csv");
        rep["phases"] = {{"phases", rows}};
        if (!tumor_err.empty()) {
          rep["phases"]["tumor_error_mm"] = stats(tumor_err);
          ctx.log.info("phases: tumor centroid error over " + std::to_string(tumor_err.size()) + " phases: mean " + mm(stats(tumor_err)["mean"]) +
                       " mm, max " + mm(stats(tumor_err)["max"]) + " mm");
          for (auto& pf : write_plot(ctx.out.string(), "tumor_cycle",
                                     line_plot_svg("Tumor centroid over the breathing cycle",
                                                   "time (s)", "centroid displacement from the start (mm)", {sim_si, sim_ap, seg_si, seg_ap})))
            plots.push_back(pf);
          // Hysteresis: the loop the tumor traces over the cycle (way in and way out apart), simulated
          // (the track up to the last phase) and from the phases' segmented tumors.
          const double t_end = tp.back()["time_s"].get<double>();
          std::vector<Vec3d> sim_path;
          for (const auto& r : tumor_track)
            if (r[0] <= t_end + 1e-9) sim_path.push_back({r[1], r[2], r[3]});
          auto loop_json = [](const std::vector<Vec3d>& path) {
            nlohmann::json j;
            for (const auto& [name, across] : {std::pair<const char*, int>{"ap_si", 1}, {"lr_si", 0}}) {
              const auto h = hysteresis_loop(path, 2, across);
              j[name] = {{"area_mm2", h.area_mm2}, {"width_mm", h.width_mm}, {"width_at_si_mm", h.width_at_mm}, {"si_amplitude_mm", h.amplitude_mm}};
            }
            return j;
          };
          if (seg_path.size() == tp.size() + 1) {
            rep["phases"]["hysteresis"] = {{"simulated", loop_json(sim_path)}, {"phases", loop_json(seg_path)},
                                           {"convention", "SI (z) against AP (y) and LR (x) of the tumor centroid from the start; width = "
                                                          "way in minus way out at equal SI (over 10-90 % of the SI amplitude)"}};
            const auto& hs = rep["phases"]["hysteresis"];
            ctx.log.info("hysteresis (AP against SI): simulated loop " + mm(hs["simulated"]["ap_si"]["area_mm2"].get<double>()) + " mm^2, width " +
                         mm(hs["simulated"]["ap_si"]["width_mm"].get<double>()) + " mm; the phases' tumors " + mm(hs["phases"]["ap_si"]["area_mm2"].get<double>()) +
                         " mm^2, width " + mm(hs["phases"]["ap_si"]["width_mm"].get<double>()) + " mm");
            Series sim_loop{"simulated", {}, {}, "#1f77b4", false, false, {}};
            Series seg_loop{"phases (segmented)", {}, {}, "#d62728", true, true, {}};
            for (const auto& p : sim_path) sim_loop.x.push_back(p[2]), sim_loop.y.push_back(p[1]);
            for (std::size_t k = 0; k < seg_path.size(); ++k) {
              seg_loop.x.push_back(seg_path[k][2]), seg_loop.y.push_back(seg_path[k][1]);
              seg_loop.point_labels.push_back(std::to_string(k % tp.size()));
            }
            for (auto& pf : write_plot(ctx.out.string(), "tumor_loop",
                                       line_plot_svg("Tumor hysteresis over the cycle (phase numbers at the segmented points)",
                                                     "SI displacement, z (mm)", "AP displacement, y (mm)", {sim_loop, seg_loop})))
              plots.push_back(pf);
          }
        }
      }
    }
    // Markers against measured trajectories.
    if (ctx.has("trajectories")) {
      if (simdir.empty()) throw UsageError("--trajectories needs --sim DIR (its markers.csv)");
      ctx.add_input("trajectories", ctx.arg("trajectories"));
      const MarkerSeries meas = read_marker_series_csv(ctx.arg("trajectories"), 2);
      const std::string simcsv = (fs::path(simdir) / "markers.csv").string();
      MarkerSeries simm = read_marker_series_csv(simcsv, 5, /*allow_empty=*/true);
      // The tumor's centroid (tumor_trajectory.csv) is a marker too: a measured trajectory named
      // "tumor" or "GTV" (an implanted marker in it, or the tumor tracked on 4D-CT) is judged
      // against it without placing a marker.
      if (!tumor_track.empty() && !simm.count("tumor")) simm["tumor"] = tumor_track;
      auto simulated = [&](std::string name) {
        auto it = simm.find(name);
        for (auto& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
        if (it == simm.end() && (name == "tumor" || name == "gtv")) it = simm.find("tumor");
        return it;
      };
      if (simm.empty())
        throw InputError(ctx.arg("trajectories") + ": the simulation has no markers (" + simcsv +
                         " is empty) and no tumor; give the markers to lungmps-voxelize --markers");
      nlohmann::json mj = nlohmann::json::object();
      std::vector<Series> series;
      const char* cols[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"};
      int ci = 0;
      for (const auto& [name, mv] : meas) {
        auto it = simulated(name);
        if (it == simm.end()) {
          std::string known;
          for (const auto& [k, v] : simm) known += (known.empty() ? "" : ", ") + k;
          throw InputError(ctx.arg("trajectories") + ": marker " + name + " is not in the simulation (markers.csv and the tumor: " + known + ")");
        }
        const auto& sv = it->second;
        double se = 0, emax = 0;
        Series sm{name + " simulated SI", {}, {}, cols[ci % 4], false, false, {}}, ms{name + " measured SI", {}, {}, cols[ci % 4], true, true, {}};
        for (const auto& r : mv) {
          // Linear interpolation of the simulated trajectory at the measured time.
          auto hi = std::lower_bound(sv.begin(), sv.end(), r[0], [](const auto& a, double t) { return a[0] < t; });
          std::array<double, 4> s = hi == sv.end() ? sv.back() : *hi;
          if (hi != sv.begin() && hi != sv.end()) {
            const auto& lo = *(hi - 1);
            const double w = (r[0] - lo[0]) / std::max(1e-12, (*hi)[0] - lo[0]);
            for (int c = 1; c < 4; ++c) s[std::size_t(c)] = lo[std::size_t(c)] + w * ((*hi)[std::size_t(c)] - lo[std::size_t(c)]);
          }
          const double e = std::sqrt(std::pow(s[1] - r[1], 2) + std::pow(s[2] - r[2], 2) + std::pow(s[3] - r[3], 2));
          se += e * e;
          emax = std::max(emax, e);
          ms.x.push_back(r[0]);
          ms.y.push_back(r[3]);
        }
        for (const auto& r : sv) { sm.x.push_back(r[0]); sm.y.push_back(r[3]); }
        series.push_back(sm);
        series.push_back(ms);
        ++ci;
        mj[name] = {{"rmse_mm", std::sqrt(se / double(mv.size()))}, {"max_error_mm", emax}, {"samples", mv.size()}};
      }
      rep["markers"] = mj;
      for (auto& f : write_plot(ctx.out.string(), "marker_trajectories",
                                line_plot_svg("Marker SI displacement: simulated and measured", "time (s)", "SI displacement (mm)", series)))
        plots.push_back(f);
    }
    // The wall time and peak memory of each stage of this run: the simulation's summary, and the
    // summaries of the stages that wrote its inputs, followed back through their inputs (never a
    // sibling folder of another run).
    if (!simdir.empty()) {
      nlohmann::json w = nlohmann::json::object(), mem = nlohmann::json::object();
      for (const auto& [name, sj] : upstream_stage_summaries(fs::path(simdir) / "simulate.json", ctx.log)) {
        w[name] = sj.value("wall_time_s", 0.0);
        if (sj.contains("peak_resident_mb")) mem[name] = sj["peak_resident_mb"];
      }
      rep["stage_wall_time_s"] = w;
      rep["stage_peak_resident_mb"] = mem;
    }
    for (const auto& p : plots) ctx.add_output(p);
    write_json_atomic(ctx.output("report.json"), rep);
    ctx.add_output("report.json");
    ctx.results = rep;
  };
  return run_stage(def, argc, argv);
}
