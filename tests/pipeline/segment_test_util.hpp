#pragma once
// What the segment stage tests share: a summary file, a small CT per phase.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "particles/grid.hpp"
#include "test_env.hpp"

namespace lungmps::segtest {

namespace fs = std::filesystem;

inline nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}
inline std::string segment_bin() { return (test::bin_dir() / "lungmps-segment").string(); }
// A small CT (24 x 20 x 12 voxels, 1.5 x 1.5 x 3 mm) with a sawtooth of HU, shifted by `phase` voxels.
inline CtVolume small_ct(std::size_t phase) {
  ImageGrid g;
  g.size = {24, 20, 12};
  g.spacing = {1.5, 1.5, 3.0};
  g.origin = {-10, -20, -300};
  CtVolume ct(g);
  for (std::size_t i = 0; i < ct.data.size(); ++i) ct.data[i] = std::int16_t(-1000 + 7 * ((i + phase) % 300));
  return ct;
}

}  // namespace lungmps::segtest
