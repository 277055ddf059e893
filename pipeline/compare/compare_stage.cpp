// The compare stage's steps that are not a report section (pipeline/compare/compare_stage.hpp).
#include "pipeline/compare/compare_stage.hpp"

#include "particles/error.hpp"
#include "pipeline/compare/compare_report.hpp"
#include "pipeline/compare/run_files.hpp"

namespace lungmps {

namespace fs = std::filesystem;

std::vector<PointPair> landmark_pairs(StageContext& ctx, const LabelVolume* start, const LabelVolume* end) {
  if (ctx.has("landmarks") && ctx.has("landmarks-dirlab")) throw UsageError("--landmarks and --landmarks-dirlab exclude each other");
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
    if (!start || !end)
      throw UsageError(std::string(ctx.has("landmarks-dirlab") ? "--landmarks-dirlab" : "--landmarks-voxels") +
                       " needs --start-labels and --end-labels (their index-to-physical transforms)");
    for (auto& p : pairs) {
      p.a = start->grid.to_physical(p.a[0], p.a[1], p.a[2]);
      p.b = end->grid.to_physical(p.b[0], p.b[1], p.b[2]);
    }
  }
  return pairs;
}

// Never a sibling folder of another run: only what the run's own summaries name as inputs.
void report_stage_costs(nlohmann::json& rep, const fs::path& simulate_json, Logger& log) {
  nlohmann::json w = nlohmann::json::object(), mem = nlohmann::json::object();
  for (const auto& [name, sj] : upstream_stage_summaries(simulate_json, log)) {
    w[name] = sj.value("wall_time_s", 0.0);
    // The global maps the drive started from (lungmps-align): their parts and their own landmark error.
    if (name == "align" && sj.contains("results")) {
      rep["alignment"] = sj["results"];
      const auto& al = sj["results"];
      if (al.contains("landmarks") && rep.contains("landmarks") && al["landmarks"].contains("affine_mm_mean"))
        log.info("landmarks: the global maps alone " + mm(al["landmarks"]["affine_mm_mean"].get<double>()) +
                 " mm (lungmps-align), the simulation " + mm(rep["landmarks"]["error_mm"]["mean"].get<double>()) + " mm");
    }
    if (sj.contains("peak_resident_mb")) mem[name] = sj["peak_resident_mb"];
  }
  rep["stage_wall_time_s"] = w;
  rep["stage_peak_resident_mb"] = mem;
}

void judge_drift(StageContext& ctx, nlohmann::json& rep) {
  const auto drift = drift_findings(rep);
  if (drift.empty()) return;
  std::string line;
  for (const auto& d : drift) line += (line.empty() ? "" : "; ") + d;
  if (!ctx.has("allow-drift")) {
    for (const auto& o : ctx.outputs) {
      std::error_code ec;
      fs::remove_all(ctx.output(o.get<std::string>()), ec);
    }
    throw NumericalError("the run drifted against its targets: " + line + " (--allow-drift keeps the result for diagnosis)");
  }
  ctx.log.warn("the run drifted against its targets: " + line + " (kept: --allow-drift)");
  rep["drift"] = drift;
}

}  // namespace lungmps
