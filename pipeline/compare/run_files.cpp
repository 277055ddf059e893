// A run's folders: the summaries of the stages that made a run's inputs, and a simulation's frames.
#include <algorithm>
#include <fstream>
#include <set>

#include "pipeline/compare/run_files.hpp"

namespace lungmps {

namespace fs = std::filesystem;

// A stage summary (DIR/<stage>.json) and, through the "inputs" it lists, the summaries of the
// stages that wrote them (an input's folder holds a summary whose "outputs" name that file), each
// once, keyed by its folder's name. A summary that cannot be read is left out with a warning.
std::vector<std::pair<std::string, nlohmann::json>> upstream_stage_summaries(const std::filesystem::path& first, Logger& log) {
  std::vector<std::pair<std::string, nlohmann::json>> out;
  std::vector<fs::path> todo{first};
  std::set<std::string> seen;
  auto canonical = [](const fs::path& p) {
    std::error_code ec;
    const auto c = fs::weakly_canonical(fs::absolute(p), ec);
    return ec ? fs::absolute(p).lexically_normal().string() : c.string();
  };
  while (!todo.empty()) {
    const fs::path f = todo.back();
    todo.pop_back();
    if (!seen.insert(canonical(f)).second || !fs::exists(f)) continue;
    nlohmann::json sj;
    try {
      std::ifstream in(f);
      sj = nlohmann::json::parse(in);
    } catch (const std::exception& ex) {
      log.warn(f.string() + ": not a readable stage summary, its time is left out (" + ex.what() + ")");
      continue;
    }
    // The phantom makes a run's input data (sample_ct/), it is not a stage of the run.
    if (sj.value("stage", std::string()) == "phantom") continue;
    out.emplace_back(fs::absolute(f).lexically_normal().parent_path().filename().string(), sj);
    if (!sj.contains("inputs") || !sj["inputs"].is_array()) continue;
    for (const auto& in : sj["inputs"]) {
      if (!in.contains("path") || !in["path"].is_string()) continue;
      const fs::path ip = in["path"].get<std::string>();
      const std::string want = canonical(ip);
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(fs::absolute(ip).parent_path(), ec)) {
        if (e.path().extension() != ".json" || e.path().filename().string().find('.') != e.path().filename().string().rfind('.')) continue;
        // A summary of this folder's stage: it lists the input among its outputs.
        try {
          std::ifstream is(e.path());
          const auto cand = nlohmann::json::parse(is);
          if (!cand.contains("outputs") || !cand.contains("stage")) continue;
          for (const auto& o : cand["outputs"]) {
            // (outputs are named relative to the summary's folder)
            const fs::path op = o.is_string() ? o.get<std::string>() : o.value("path", std::string());
            if (!op.empty() && canonical(op.is_absolute() ? op : e.path().parent_path() / op) == want) {
              todo.push_back(e.path());
              break;
            }
          }
        } catch (const std::exception&) {
          continue;  // not a stage summary
        }
      }
    }
  }
  return out;
}

std::vector<std::filesystem::path> simulation_frames(const std::filesystem::path& dir, std::size_t step) {
  std::vector<std::filesystem::path> frames;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".vtu" && e.path().filename().string().rfind("frame_", 0) == 0) frames.push_back(e.path());
  std::sort(frames.begin(), frames.end());
  if (step <= 1) return frames;
  std::vector<std::filesystem::path> every;
  for (std::size_t f = 0; f < frames.size(); f += step) every.push_back(frames[f]);
  if (!frames.empty() && every.back() != frames.back()) every.push_back(frames.back());
  return every;
}

}  // namespace lungmps
