#pragma once
// Small CSV reader/writer for landmark and marker files (comma separated, '#' comments,
// an optional header line whose fields are not numbers).
#include <array>
#include <map>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps {

struct NamedPoint {
  std::string name;
  Vec3d p;
};
struct PointPair {
  std::string name;
  Vec3d a, b;  // start and end positions (mm)
};

// "name,x_mm,y_mm,z_mm" per line.
std::vector<NamedPoint> read_points_csv(const std::string& path);
// "name,x0,y0,z0,x1,y1,z1" per line; also accepts 6 numbers without a name (names become p1, p2, ...).
std::vector<PointPair> read_point_pairs_csv(const std::string& path);
// Marker time series "time_s,marker,..." with x,y,z at columns value_column..value_column+2
// (mm): the simulation's markers.csv (value_column 5: the displacement) or a measured trajectory
// file "time_s,marker,dx_mm,dy_mm,dz_mm" (value_column 2). Rows per marker in file order: {t, x, y, z}.
using MarkerSeries = std::map<std::string, std::vector<std::array<double, 4>>>;
MarkerSeries read_marker_series_csv(const std::string& path, std::size_t value_column, bool allow_empty = false);

// DIR-Lab landmark files as they come: one file per phase, "x y z" per line (whitespace separated),
// 1-based voxel indices; row k of one file is row k of the other. Returns 0-based indices (a: start,
// b: end), named p001, p002, ...; the caller maps them through each image's index-to-physical
// transform. Different row counts, a bad number or an index below 1 fail, naming the file and line.
std::vector<PointPair> read_dirlab_pairs(const std::string& start_path, const std::string& end_path);

std::string point_pairs_csv(const std::vector<PointPair>& pairs);

// Splits one CSV line on commas (no quoting), trimming spaces.
std::vector<std::string> split_csv_line(const std::string& line);

}  // namespace lungmps
