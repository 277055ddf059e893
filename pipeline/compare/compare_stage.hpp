#pragma once
// The compare stage's own steps that are not a report section: the landmark options read into
// physical point pairs, the run's stage costs gathered, and the verdict on a run that drifted.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "particles/grid.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"

namespace lungmps {

// --landmarks (CSV, mm or with --landmarks-voxels voxel indices) or --landmarks-dirlab START,END
// (DIR-Lab's files): the pairs in mm, voxel indices through each label map's own index-to-physical
// transform (start and end must then be given). Records the files as inputs.
std::vector<PointPair> landmark_pairs(StageContext& ctx, const LabelVolume* start, const LabelVolume* end);

// The wall time and peak memory of each stage of the run (rep.stage_wall_time_s,
// rep.stage_peak_resident_mb): simulate's summary and the summaries of the stages that wrote its
// inputs, followed back through their inputs; lungmps-align's results as rep.alignment.
void report_stage_costs(nlohmann::json& rep, const std::filesystem::path& simulate_json, Logger& log);

// A run that drifted against its targets (drift_findings) is a failure, not a result: without
// --allow-drift every output so far is removed and a NumericalError names the findings; with it the
// findings are logged and kept as rep.drift.
void judge_drift(StageContext& ctx, nlohmann::json& rep);

}  // namespace lungmps
