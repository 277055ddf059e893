#pragma once
// Global alignment of a label's start surface to its end surface (lungmps-align): a translation
// from the masks' centroids, then a rigid map, then an affine map, each fitted to the pleural
// surfaces by their signed distance maps. Millimetres in the patient (LPS) frame throughout.
//
// The map is y = A (x - c) + c + t, c the start centroid. Each fitted stage minimises, by
// Levenberg-Marquardt with Cauchy weights w = 1 / (1 + (r / sigma)^2) (iteratively reweighted),
// the symmetric surface mismatch
//   E = sum_{x in S_start} rho(D_end(phi(x)) - D_start(x)) + sum_{y in S_end} rho(D_start(phi^-1(y)) - D_end(y))
// over the voxel centres on both sides of each pleural surface (S: the voxels with a face
// neighbour on the other side; D: the voxel-face signed distance, negative inside), so that each
// surface's level set is carried onto the other's. Where a scan cuts the lungs (an open face at the
// image's edge), the mapped point that falls within `border_mm` of the other image's edge, or
// outside it, is left out: an open face is not a surface. The rigid stage rotates about c by
// exp([w]x) increments; the affine stage has all twelve parameters.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "particles/grid.hpp"

namespace lungmps::seg {

// y = A (x - centre) + centre + t (mm).
struct AffineMap {
  Mat3d A{1, 0, 0, 0, 1, 0, 0, 0, 1};
  Vec3d t{0, 0, 0};
  Vec3d centre{0, 0, 0};
  Vec3d apply(const Vec3d& x) const;
  Vec3d apply_inverse(const Vec3d& y) const;
  double det() const;
};

// A map's parts: the rotation R and the symmetric stretch S of A = R S (polar decomposition), the
// rotation as an angle about an axis, the principal stretches (S's eigenvalues, ascending) with
// their axes, and the volume ratio det A.
struct AffineParts {
  double rotation_deg = 0;
  Vec3d rotation_axis{0, 0, 1};
  Vec3d stretches{1, 1, 1};
  Mat3d stretch_axes{1, 0, 0, 0, 1, 0, 0, 0, 1};  // columns, one per stretch
  double volume_ratio = 1;
};
AffineParts decompose(const AffineMap& m);

struct AlignParams {
  std::string model = "affine";             // the last stage for the lungs: translation | rigid | affine
  std::string tumor_model = "translation";  // ... for the tumor (label 4): a roundish body tells no rotation
  double robust_mm = 5;                     // sigma of the Cauchy weights
  double border_mm = 5;                     // a mapped point this close to the other image's edge is left out
  double closing_mm = 10;                   // the pleural surface: each label closed by this and filled (as the targets are)
  long max_points = 40000;                  // surface points per side (a regular subsample beyond this)
  long iterations = 100;                    // Levenberg-Marquardt iterations per stage, at most
};
AlignParams read_align_params(ConfigReader& r);

struct AlignStage {
  std::string name;  // translation | rigid | affine
  AffineMap map;
  double rms_mm = 0;       // root mean square surface mismatch (both sides, unweighted, inliers within 3 sigma)
  double mean_abs_mm = 0;  // mean |mismatch| over every point used
  double inlier_fraction = 0;
  double dice = 0;  // start mask mapped by the stage against the end mask
  long iterations = 0;
};

struct LabelAlignment {
  std::uint8_t label = 0;
  double start_ml = 0, end_ml = 0;
  Vec3d start_centroid{0, 0, 0}, end_centroid{0, 0, 0};
  std::size_t start_points = 0, end_points = 0;
  double dice_before = 0;
  std::vector<AlignStage> stages;  // in order; the last is the map
  const AffineMap& map() const { return stages.back().map; }
};

// Aligns each of `labels` that both maps hold (the others are skipped, and named through info);
// the maps may lie on different grids. Throws InputError when no label is in both.
std::vector<LabelAlignment> align_labels(const LabelVolume& start, const LabelVolume& end, const std::vector<std::uint8_t>& labels,
                                         const AlignParams& p, const std::function<void(const std::string&)>& info);

}  // namespace lungmps::seg
