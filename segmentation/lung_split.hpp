#pragma once
// Right and left lung told apart: a region that holds both lungs parted at their contact, and a lung
// mask whose two lungs are one label split into labels 1 (right) and 2 (left).
#include <cstdint>
#include <string>

#include "particles/grid.hpp"

namespace lungmps::seg {

// The centroid (mm) of the voxels of component `id` of a component map.
Vec3d centroid_of(const Volume<std::uint32_t>& lab, std::uint32_t id);

// Grows labels la (from the cores == ca) and lb (cores == cb) geodesically inside mask (face
// connectivity, breadth first) and writes them into out where mask is set.
void geodesic_split(const LabelVolume& mask, const Volume<std::uint32_t>& cores, std::uint32_t ca, std::uint32_t cb, LabelVolume& out,
                    std::uint8_t la, std::uint8_t lb);

// Two lungs that touch (the anterior or posterior junction line) parted: `region` (non-zero) eroded
// by a ball of growing radius, in steps of its finest spacing up to max_erosion_mm, until two cores
// appear that lie side by side along the patient's left-right axis (their centroids min_lr_mm or
// more apart in LPS x, and further apart in x than in y or z; the smaller at least an eighth of the
// larger), which then grow back geodesically inside the region: the core on the patient's right
// (smaller x) becomes label 1 of `out`, the other 2. False (out untouched) where no erosion parts
// it. *depth_mm: the erosion that parted it.
bool split_joined_lungs(const LabelVolume& region, double max_erosion_mm, double min_lr_mm, LabelVolume& out, double* depth_mm);

// A lung mask that holds both lungs as one label (label 1, no label 2: Learn2Reg's masks, breath-hold
// masks) split into the right (1) and left (2) lung: by its two largest face-connected bodies, the one
// on the patient's right (smaller LPS x) label 1, smaller pieces of label 1 joining the lung whose
// centroid is nearer along x; where label 1 is one body (the second largest under 10 % of the
// largest: the lungs touch) parted at their contact (split_joined_lungs, up to 30 mm deep). Other
// labels are kept. A map that already has label 2 comes back unchanged (`split` false); so does one
// whose single body no erosion parts (a mask of one lung: `one_body`).
struct LungSplit {
  LabelVolume labels;
  bool split = false;
  bool joined = false;    // the lungs touched and were parted by erosion
  double erosion_mm = 0;  // ... that deep
  bool one_body = false;  // label 1 is one body that no erosion parts: kept as it is
  double right_ml = 0, left_ml = 0;
};
LungSplit split_lung_label(const LabelVolume& in, const std::string& source);

}  // namespace lungmps::seg
