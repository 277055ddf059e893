// The fuzz entries for the text and .vtu readers (no ITK): see fuzz_entries.hpp.
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "fuzz_entries.hpp"
#include "particles/config.hpp"
#include "particles/error.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/stage/csv.hpp"
#include "segmentation/segment_lungs.hpp"
#include "solver/scene.hpp"

namespace lungmps::fuzz {

// The readers take paths: each input is written to a file of the process's own.
std::string as_file(const std::uint8_t* data, std::size_t size, const std::string& ext) {
  const auto p = std::filesystem::temp_directory_path() / ("lungmps-fuzz-" + std::to_string(::getpid()) + ext);
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return p.string();
}

// Runs `f`; a lungmps error is a refusal (false), anything else escapes.
template <typename F>
bool refusal_or(F&& f) {
  try {
    f();
    return true;
  } catch (const Error&) { return false; }
}

bool scene_json(const std::uint8_t* data, std::size_t size) {
  const std::string path = as_file(data, size, ".json");
  return refusal_or([&] { (void)solver::read_scene_file(path); });
}

bool params_json(const std::uint8_t* data, std::size_t size) {
  const std::string path = as_file(data, size, ".json");
  return refusal_or([&] {
    const auto doc = read_json_file(path);
    ConfigReader r(doc, path);
    (void)seg::read_segment_params(r);
    r.finish();
    (void)r.effective().dump();
  });
}

bool vtu(const std::uint8_t* data, std::size_t size) {
  const std::string path = as_file(data, size, ".vtu");
  const bool a = refusal_or([&] { (void)read_particles_vtu(path); });
  const bool b = refusal_or([&] { (void)read_points_vtu(path); });
  return a || b;
}

bool csv(const std::uint8_t* data, std::size_t size) {
  const std::string path = as_file(data, size, ".csv");
  const bool a = refusal_or([&] { (void)read_points_csv(path); });
  const bool b = refusal_or([&] { (void)read_point_pairs_csv(path); });
  const bool c = refusal_or([&] { (void)read_marker_series_csv(path, 2); });
  const bool d = refusal_or([&] { (void)read_marker_series_csv(path, 5); });
  return a || b || c || d;
}

const std::map<std::string, Entry>& entries() {
  static const std::map<std::string, Entry> m = {
      {"scene_json", scene_json}, {"params_json", params_json}, {"vtu", vtu}, {"csv", csv}, {"image", image}};
  return m;
}

}  // namespace lungmps::fuzz
