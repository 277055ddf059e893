#pragma once
// What the two halves of the lung segmentation share (segmentation/ only): segment_thorax in
// segment_lungs.cpp finds air, body and the lung candidates on the whole CT; segment_lung_box in
// segment_lung_box.cpp separates, closes and labels the lungs, airways and tumor in their box.
#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "segmentation/segment_lungs.hpp"

namespace lungmps::seg::segment_detail {

using Clock = std::chrono::steady_clock;

inline constexpr long kFace[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};

struct Timer {
  SegmentResult& r;
  Clock::time_point t0 = Clock::now();
  void lap(const std::string& what) {
    const auto t1 = Clock::now();
    r.timings_s.push_back({what, std::chrono::duration<double>(t1 - t0).count()});
    t0 = t1;
  }
};

// Flood fill from seeds over voxels where allowed(lin) is true.
template <typename Allowed>
std::vector<std::size_t> flood(const ImageGrid& g, const std::vector<std::size_t>& seeds, Allowed allowed,
                               std::size_t max_voxels = SIZE_MAX) {
  std::vector<std::uint8_t> seen(g.voxel_count(), 0);
  std::vector<std::size_t> out, stack;
  for (auto s : seeds)
    if (allowed(s) && !seen[s]) {
      seen[s] = 1;
      stack.push_back(s);
    }
  const long nx = long(g.size[0]), ny = long(g.size[1]);
  while (!stack.empty()) {
    const std::size_t c = stack.back();
    stack.pop_back();
    out.push_back(c);
    if (out.size() > max_voxels) return out;
    const long i = long(c % g.size[0]), j = long((c / g.size[0]) % g.size[1]), k = long(c / (g.size[0] * g.size[1]));
    for (const auto& o : kFace) {
      const long a = i + o[0], b = j + o[1], cc = k + o[2];
      if (!g.inside(a, b, cc)) continue;
      const std::size_t n = std::size_t(a + nx * (b + ny * cc));
      if (seen[n] || !allowed(n)) continue;
      seen[n] = 1;
      stack.push_back(n);
    }
  }
  return out;
}

inline double ml(std::size_t voxels, const ImageGrid& g) { return double(voxels) * g.voxel_volume_mm3() / 1000.0; }

// The lungs, airways and tumor inside the box around the lung candidates (cand: 1 where a lung may be).
SegmentResult segment_lung_box(const CtVolume& ct, const LabelVolume& cand, const SegmentParams& p,
                               const std::optional<Vec3d>& tumor_seed_mm, const LabelVolume* tumor_mask, const InfoFn& info);

}  // namespace lungmps::seg::segment_detail
