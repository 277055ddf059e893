#pragma once
// A run's folders: the summaries of the stages that made a run's inputs, and a simulation's frames.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/stage/log.hpp"

namespace lungmps {

// A stage summary (DIR/<stage>.json) and, through the "inputs" it lists, the summaries of the
// stages that wrote them (an input's folder holds a summary whose "outputs" name that file), each
// once, keyed by its folder's name; the phantom (input data, not a stage of the run) is left out.
// A summary that cannot be read is left out with a warning.
std::vector<std::pair<std::string, nlohmann::json>> upstream_stage_summaries(const std::filesystem::path& first, Logger& log);

// A simulation's frames (frame_NNNNNN.vtu in `dir`, in order), every `step`-th and the last.
std::vector<std::filesystem::path> simulation_frames(const std::filesystem::path& dir, std::size_t step);

}  // namespace lungmps
