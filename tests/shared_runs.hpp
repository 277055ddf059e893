#pragma once
// Stage runs that several pipeline tests read, made once (CTest fixtures). Each has a setup test,
// Fixture.<name> in tests/CMakeLists.txt (`lungmps_test_fixtures <name>`), that makes it afresh in
// <build>/test-fixtures/<name> before the tests that name it run; a test binary run by hand makes
// it on first use. A run is reused while its stamp names the same command and is newer than the
// stage binary; the tests read it and leave it as it is.
#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "test_env.hpp"

namespace lungmps::test {

struct SharedRun {
  const char* name;
  const char* input;  // under shared_data() (the run is skipped, nothing made, when it is absent), or source_dir()
  bool in_source;     // the input is the project's own (sample_ct/)
  const char* stage;  // the binary whose age the stamp is checked against
  std::string (*args)(const std::filesystem::path& input);
};

inline const SharedRun* find_shared_run(const std::string& name) {
  // The TCIA series segmented with the tumor grown from its seed (SegmentRealData: the labels'
  // figures, and the RTSTRUCT round trip that starts from that tumor).
  // sample_ct's true exhale labels as particles at 10 mm (SimulateStage: the unbalanced-load
  // warning and the two calibration runs).
  static const SharedRun runs[] = {
      {"tcia_seed", "tcia-lung-dx-a0001/dicom", false, "lungmps-segment",
       [](const std::filesystem::path& in) { return " --ct " + in.string() + " --tumor-seed 45,200,-201"; }},
      {"sample_ct_10mm", "sample_ct/exhale_labels.nii.gz", true, "lungmps-voxelize",
       [](const std::filesystem::path& in) { return " --labels " + in.string() + " --spacing-mm 10"; }},
  };
  for (const auto& r : runs)
    if (name == r.name) return &r;
  return nullptr;
}

inline std::filesystem::path shared_runs_dir() { return bin_dir().parent_path() / "test-fixtures"; }

// Makes the run in shared_runs_dir()/name (again when `force`, or when its stamp is missing, names
// another command or is older than the stage binary). Returns the folder; throws std::runtime_error
// when the stage fails. Nothing is made when the shared input is absent (the tests skip then).
inline std::filesystem::path shared_run(const std::string& name, bool force = false) {
  namespace fs = std::filesystem;
  const SharedRun* r = find_shared_run(name);
  if (!r) throw std::runtime_error("no shared run named '" + name + "'");
  const fs::path dir = shared_runs_dir() / name, stamp = shared_runs_dir() / (name + ".stamp");
  const fs::path in = (r->in_source ? source_dir() : shared_data()) / r->input, bin = bin_dir() / r->stage;
  if (!fs::exists(in)) return dir;
  const std::string cmd = bin.string() + r->args(in) + " --out " + dir.string();
  std::error_code ec;
  const bool fresh = !force && fs::exists(stamp) && slurp(stamp) == cmd && fs::last_write_time(stamp, ec) >= fs::last_write_time(bin, ec);
  if (fresh) return dir;
  fs::remove(stamp, ec);
  fs::remove_all(dir, ec);
  fs::create_directories(shared_runs_dir());
  if (run(cmd + " 2> " + (shared_runs_dir() / (name + ".stderr.txt")).string()) != 0)
    throw std::runtime_error("shared run " + name + " failed: " + cmd + " (stderr in " +
                             (shared_runs_dir() / (name + ".stderr.txt")).string() + ")");
  write_file(stamp, cmd);
  return dir;
}

}  // namespace lungmps::test
