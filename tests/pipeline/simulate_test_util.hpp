#pragma once
// What the simulate stage tests share: the binaries, sample_ct's particles at 10 mm, a summary.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "shared_runs.hpp"
#include "test_env.hpp"

namespace lungmps::simtest {

namespace fs = std::filesystem;
using nlohmann::json;

inline std::string bin(const char* s) { return (test::bin_dir() / s).string(); }
// sample_ct's true exhale labels as particles at 10 mm (the shared run sample_ct_10mm).
inline fs::path sample_ct_10mm() { return test::shared_run("sample_ct_10mm") / "particles.vtu"; }
inline json read_json(const fs::path& p) {
  std::ifstream f(p);
  return json::parse(f);
}

}  // namespace lungmps::simtest
