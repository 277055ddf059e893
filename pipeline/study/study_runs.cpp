// lungmps-study's cases over finished runs (pipeline/study/study_cases.hpp): "runs", the landmark
// error of workflow runs against their wall time, and "cohort", one row a patient with its plots.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "particles/error.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/study/study_cases.hpp"
#include "pipeline/study/study_util.hpp"

namespace lungmps {

using namespace lungmps::study;
using nlohmann::json;
namespace fs = std::filesystem;

// Case "runs": finished workflow runs (make run / make study-sample), each a folder with
// voxelize/, simulate/ and compare/; error = the mean landmark error of compare/report.json
// against the wall time of voxelize + simulate (+ register when the run has one), one curve per
// integrator.
void run_runs_case(StageContext& ctx) {
  if (!ctx.has("runs")) throw UsageError("--case runs needs --runs DIR1,DIR2,.. (folders of make run)");
  std::map<std::string, Series> curves;
  std::string csv =
      "# error: mean landmark error (mm) of compare/report.json; wall: voxelize + simulate (+ register) (s)\n"
      "run,integrator,spacing_mm,particles,steps,wall_s,landmark_error_mm,no_motion_mm,p95_mm,dice_right,dice_left,tumor_centroid_error_"
      "mm\n";
  json table = json::array();
  for (const auto& dir : split_names(ctx.arg("runs"))) {
    const fs::path d(dir);
    for (const char* f : {"voxelize/voxelize.json", "simulate/simulate.json", "compare/report.json"})
      if (!fs::exists(d / f)) throw InputError((d / f).string() + ": missing (is " + dir + " a finished run?)");
    const json vox = read_json_file((d / "voxelize/voxelize.json").string());
    const json sim = read_json_file((d / "simulate/simulate.json").string());
    const json rep = read_json_file((d / "compare/report.json").string());
    ctx.add_input("run " + dir, (d / "compare/report.json").string());
    if (!rep.contains("landmarks")) throw InputError((d / "compare/report.json").string() + ": no landmark errors (run with LANDMARKS=)");
    // The registration (the registration drive's) is part of what the run costs.
    const double reg_s = num(rep, {"stage_wall_time_s", "register"});
    const double wall =
        num(rep, {"stage_wall_time_s", "voxelize"}) + num(rep, {"stage_wall_time_s", "simulate"}) + (std::isnan(reg_s) ? 0.0 : reg_s);
    const double err = num(rep, {"landmarks", "error_mm", "mean"});
    const std::string integ = sim["results"].value("integrator", std::string("?"));
    const double spacing = num(vox, {"results", "spacing_mm"});
    char row[512];
    std::snprintf(row, sizeof row, "%s,%s,%g,%.0f,%.0f,%.2f,%.3f,%.3f,%.3f,%.4f,%.4f,%.3f\n", dir.c_str(), integ.c_str(), spacing,
                  num(sim, {"results", "particles"}), num(sim, {"results", "steps"}), wall, err,
                  num(rep, {"landmarks", "no_motion_mm", "mean"}), num(rep, {"landmarks", "error_mm", "p95"}),
                  num(rep, {"labels", "right_lung", "dice_simulated_vs_end"}), num(rep, {"labels", "left_lung", "dice_simulated_vs_end"}),
                  num(rep, {"tumor", "centroid_error_norm_mm"}));
    csv += row;
    ctx.log.info(std::string(row, std::strlen(row) - 1));
    auto& c = curves[integ];
    if (c.label.empty()) c = Series{integ, {}, {}, kColours[curves.size() % 6], false, false, {}};
    c.x.push_back(wall);
    c.y.push_back(err);
    char lab[32];
    std::snprintf(lab, sizeof lab, "%g mm", spacing);
    c.point_labels.push_back(lab);
    table.push_back({{"run", dir}, {"integrator", integ}, {"spacing_mm", spacing}, {"wall_s", wall}, {"landmark_error_mm", err}});
  }
  std::vector<Series> series;
  for (auto& [k, c] : curves) series.push_back(c);
  write_text_atomic(ctx.output("study.csv"), csv);
  ctx.add_output("study.csv");
  for (const auto& p : write_plot(ctx.out.string(), "study",
                                  line_plot_svg("Workflow runs: mean landmark error vs wall time; points: particle spacing",
                                                "wall time (s)", "mean landmark error (mm)", series)))
    ctx.add_output(p);
  ctx.results = {{"case", "runs"}, {"reference", "landmarks of each run's compare/report.json"}, {"runs", table}};
}

// Case "cohort": the finished runs of a cohort (workflow/Snakefile: one folder per patient, named
// by the patient), one row per patient: particles, wall time and peak memory over the run's stages,
// landmark error against no motion, Dice per lung, and the tumor's motion (its simulated centroid
// shift beside the end CT's) and centroid error. Writes DIR/cohort.csv, DIR/cohort_landmarks.svg and
// DIR/cohort_tumor.svg (and .png): the patients along x.
void run_cohort_case(StageContext& ctx) {
  if (!ctx.has("runs")) throw UsageError("--case cohort needs --runs DIR1,DIR2,.. (one finished run folder per patient)");
  std::string csv =
      "# one row per patient: lungmps-study --case cohort; wall: all stages of the run (s), peak: the largest stage's peak "
      "resident memory (MB); landmark and tumor figures from compare/report.json (mm)\n"
      "patient,spacing_mm,particles,wall_s,peak_mb,landmarks,landmark_error_mm,no_motion_mm,p95_mm,dice_right,dice_left,"
      "tumor_motion_simulated_mm,tumor_motion_end_mm,tumor_centroid_error_mm,tumor_volume_change_simulated\n";
  json table = json::array();
  Series err{"simulated", {}, {}, kColours[0], false, true, {}}, still{"no motion", {}, {}, kColours[1], true, true, {}};
  Series tsim{"tumor, simulated", {}, {}, kColours[0], false, true, {}}, tend{"tumor, end CT", {}, {}, kColours[2], true, true, {}};
  int k = 0;
  for (const auto& dir : split_names(ctx.arg("runs"))) {
    const fs::path d(dir);
    for (const char* f : {"voxelize/voxelize.json", "simulate/simulate.json", "compare/compare.json", "compare/report.json"})
      if (!fs::exists(d / f)) throw InputError((d / f).string() + ": missing (is " + dir + " a finished run?)");
    const std::string patient =
        fs::path(dir).filename().empty() ? fs::path(dir).parent_path().filename().string() : fs::path(dir).filename().string();
    const json vox = read_json_file((d / "voxelize/voxelize.json").string());
    const json sim = read_json_file((d / "simulate/simulate.json").string());
    const json cmp = read_json_file((d / "compare/compare.json").string());
    const json rep = read_json_file((d / "compare/report.json").string());
    ctx.add_input("run " + patient, (d / "compare/report.json").string());
    double wall = num(cmp, {"wall_time_s"}), peak = num(cmp, {"peak_resident_mb"});
    for (const char* key : {"stage_wall_time_s", "stage_peak_resident_mb"})
      if (rep.contains(key) && rep[key].is_object())
        for (const auto& [st, v] : rep[key].items())
          if (v.is_number()) {
            if (std::strcmp(key, "stage_wall_time_s") == 0) wall += v.get<double>();
            else peak = std::max(peak, v.get<double>());
          }
    const double e = num(rep, {"landmarks", "error_mm", "mean"}), nm = num(rep, {"landmarks", "no_motion_mm", "mean"});
    const double ts = norm3(rep, {"tumor", "centroid_shift_simulated_mm"}), te = norm3(rep, {"tumor", "centroid_shift_end_mm"});
    const double n_lm = num(rep, {"landmarks", "error_mm", "n"});
    std::string row =
        patient + "," + cell(num(vox, {"results", "spacing_mm"}), "%g") + "," + cell(num(sim, {"results", "particles"}), "%.0f") + "," +
        cell(wall, "%.1f") + "," + cell(peak, "%.0f") + "," + cell(n_lm, "%.0f") + "," + cell(e) + "," + cell(nm) + "," +
        cell(num(rep, {"landmarks", "error_mm", "p95"})) + "," + cell(num(rep, {"labels", "right_lung", "dice_simulated_vs_end"}), "%.4f") +
        "," + cell(num(rep, {"labels", "left_lung", "dice_simulated_vs_end"}), "%.4f") + "," + cell(ts) + "," + cell(te) + "," +
        cell(num(rep, {"tumor", "centroid_error_norm_mm"})) + "," + cell(num(rep, {"tumor", "volume_change_simulated"}), "%.4f") + "\n";
    csv += row;
    ctx.log.info(row.substr(0, row.size() - 1));
    ++k;
    auto add = [&](Series& s, double v) {
      if (std::isnan(v)) return;
      s.x.push_back(k);
      s.y.push_back(v);
      s.point_labels.push_back(patient);
    };
    add(err, e);
    add(still, nm);
    add(tsim, ts);
    add(tend, te);
    table.push_back({{"patient", patient},
                     {"run", dir},
                     {"wall_s", wall},
                     {"peak_mb", peak},
                     {"landmark_error_mm", std::isnan(e) ? json(nullptr) : json(e)},
                     {"tumor_motion_simulated_mm", std::isnan(ts) ? json(nullptr) : json(ts)}});
  }
  write_text_atomic(ctx.output("cohort.csv"), csv);
  ctx.add_output("cohort.csv");
  if (!err.x.empty())
    for (const auto& p :
         write_plot(ctx.out.string(), "cohort_landmarks",
                    line_plot_svg("Cohort: mean landmark error per patient", "patient", "mean landmark error (mm)", {err, still})))
      ctx.add_output(p);
  if (!tsim.x.empty())
    for (const auto& p :
         write_plot(ctx.out.string(), "cohort_tumor",
                    line_plot_svg("Cohort: tumor centroid motion per patient", "patient", "centroid motion (mm)", {tsim, tend})))
      ctx.add_output(p);
  ctx.results = {{"case", "cohort"}, {"patients", table}};
}

}  // namespace lungmps
