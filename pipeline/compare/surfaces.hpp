#pragma once
// Label-map surfaces for ParaView (.vtp): VTK discrete flying edges, windowed-sinc smoothing, points
// in the patient frame (mm). VTK is used in surfaces.cpp only (an output edge).
#include <functional>
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps {

struct Surface {
  std::vector<double> x, y, z;                                      // points (mm, LPS)
  std::vector<std::int64_t> triangles;                              // 3 point indices each
  std::vector<std::pair<std::string, std::vector<double>>> arrays;  // 1 value per point
};

// The smoothed surface of label `l` (empty when the label is absent).
Surface label_surface(const LabelVolume& labels, std::uint8_t l, int smoothing_iterations = 20);
void write_surface_vtp(const std::string& path, const Surface& s);

}  // namespace lungmps
