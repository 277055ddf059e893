#pragma once
// The alignment file lungmps-align writes (DIR/alignment.json) and lungmps-simulate --alignment
// reads: per label the global map from start to end, y = A (x - c) + c + t (mm, LPS), with its
// parts and each fitted stage's figures; and the align stage's summary figures.
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/grid.hpp"
#include "pipeline/stage/csv.hpp"
#include "segmentation/align.hpp"

namespace lungmps {

nlohmann::json alignment_json(const std::vector<seg::LabelAlignment>& al, const std::string& start_file, const std::string& end_file);

struct LabelMap {
  std::uint8_t label = 0;
  seg::AffineMap map;
};
// Reads and checks an alignment file: InputError naming the file and the entry for a missing or
// non-finite matrix, translation or centre, a map that is not invertible or turns a body inside
// out (det A <= 0), or a label given twice.
std::vector<LabelMap> read_alignment(const std::string& path);

// The map that applies at a start point: that of the label the start map holds there, else of the
// aligned label whose start centroid is nearest.
const seg::AffineMap& map_at(const std::vector<seg::LabelAlignment>& al, const LabelVolume& start, const Vec3d& p_mm);

// The stage's results: per label the final map's parts and each stage's figures; with landmark
// pairs, their error under each stage's maps against no motion (logged through info).
nlohmann::json alignment_results(const std::vector<seg::LabelAlignment>& al, const LabelVolume& start, const std::vector<PointPair>& pairs,
                                 const std::function<void(const std::string&)>& info);

}  // namespace lungmps
