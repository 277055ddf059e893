#pragma once
// What lungmps-compare computes, as library code: the start labels and CT carried by the particles'
// displacement field onto the end grid (forward, and pulled back through the field's inverse), the
// CT similarity inside the lungs, the lungs' extents, and the stage summaries of a run.
#include <array>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "particles/grid.hpp"
#include "pipeline/compare/run_files.hpp"
#include "particles/interpolate.hpp"
#include "pipeline/stage/log.hpp"
#include "segmentation/rtstruct.hpp"

namespace lungmps {

// Moves the voxels of the start label map by the particle field into the `target` grid (nearest
// voxel), then closes the small gaps that forward mapping leaves (airways, label 3, are not
// carried). With `forward`, also the field itself on the start grid (mm; zero where undefined) and
// `defined` (1 where a tissue voxel has particles within the field's support).
LabelVolume warp_labels(const LabelVolume& start, const ImageGrid& target, const DisplacementField& u, VectorVolume* forward = nullptr,
                        LabelVolume* defined = nullptr);

// The pull-back field on the end grid (ITK's and plastimatch's convention for warping: output(y) =
// input(y + u(y))): for each voxel y of `deformed`'s grid in and within four voxels of the forward
// field's reach, the start point X with X + u(X) = y by fixed-point iteration X <- y - u(X) from
// the start voxel the forward field put nearest (or a neighbour's); u(y) = X - y where the
// iteration lands within a quarter voxel of y. `defined` is 1 where it does.
void pullback_field(const VectorVolume& forward, const LabelVolume& forward_defined, const LabelVolume& deformed,
                    const DisplacementField& u, VectorVolume* back, LabelVolume* defined);

// The start labels warped by the pull-back field: out(y) = start(y + u(y)) (nearest voxel) where
// `back_defined` is 1, `pushed` (the forward-mapped labels) elsewhere; airways are not carried.
LabelVolume pull_labels_back(const LabelVolume& start, const VectorVolume& back, const LabelVolume& back_defined,
                             const LabelVolume& pushed);

// The start labels carried by the particles' field onto `target`, with the fields that carried
// them: warp_labels (forward field and mask on the start grid), pullback_field (on `target`), and
// the labels pulled back (pull_labels_back: no holes, the volume the moved surface encloses).
struct Deformation {
  VectorVolume forward, back;
  LabelVolume forward_defined, back_defined, labels;
};
Deformation deform_labels(const LabelVolume& start, const ImageGrid& target, const DisplacementField& u);

// The start CT on the pull-back field's grid: out(y) = ct(y + u(y)) (trilinear) where `defined`
// is 1, ct(y) elsewhere (the start CT shows through unmoved, as with plastimatch's warp).
CtVolume pull_ct_back(const CtVolume& ct, const VectorVolume& back, const LabelVolume& defined);

// Normalised cross-correlation and mean |difference| (HU) of two CTs on one grid inside the lungs
// (labels 1 and 2) of `region`.
struct CtSimilarity {
  std::size_t n = 0;
  double ncc = 0, mean_abs = 0;
};
CtSimilarity ct_similarity(const CtVolume& a, const CtVolume& b, const LabelVolume& region);

// SI length of a label, and its LR and AP widths in the upper and lower thirds of its SI range.
// `sup`: the particles' superior_z (+1: +z superior; -1: voxelize found the z axis flipped), so that
// "upper" is the anatomy's.
struct Extent {
  double si = 0, lr_upper = 0, lr_lower = 0, ap_upper = 0, ap_lower = 0;
};
Extent extent(const LabelVolume& v, std::uint8_t l, double sup);
nlohmann::json extent_json(const Extent& e);

// A centroid track (time s, displacement x y z mm; times increasing) at time t: linear between
// the two samples around t, held at the ends; throws InputError on an empty track.
Vec3d track_at(const std::vector<std::array<double, 4>>& track, double t);

// The loop a closed breathing path (points in order, the last joined back to the first) traces in
// the plane of two axes (`along`: the main motion, SI = 2; `across`: AP = 1 or LR = 0), the
// hysteresis of Seppenwoolde et al. 2002 (Int J Radiat Oncol Biol Phys 53:822): the enclosed area
// (shoelace, mm^2), and the widest separation along `across` of the way out (start -> the point
// furthest along `along`) and the way back, at equal positions along `along` (over 10-90 % of the
// amplitude), with the amplitude and where (displacement along `along` from the start) it is.
struct HysteresisLoop {
  double area_mm2 = 0;
  double width_mm = 0;     // signed: way out minus way back, where |.| is largest
  double width_at_mm = 0;  // along `along`, from the start
  double amplitude_mm = 0;
};
HysteresisLoop hysteresis_loop(const std::vector<Vec3d>& path, int along, int across);

// The ROIs of an RT Structure Set from a label map: the lungs and tumor present, named as TG-263
// does (Lung_R, Lung_L, GTV), numbered by their labels, contoured on the map's slices.
std::vector<seg::RtRoi> rtstruct_rois(const LabelVolume& v);

}  // namespace lungmps
