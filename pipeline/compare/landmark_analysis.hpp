#pragma once
// What a landmark error is made of: how much of it is a mean offset, how much of the true motion no
// affine map explains, how far the predicted field follows the true one axis by axis, and, for the
// points at the start surface, how the true motion and the error split into the part normal to the
// surface (what a surface-driven model is given) and the part along it (the pleura's sliding,
// which a label map does not carry). Pure arithmetic on point triples: no images, no VTK.
#include <array>
#include <vector>

#include <nlohmann/json.hpp>

#include "particles/grid.hpp"

namespace lungmps {

struct LandmarkSample {
  Vec3d start{0, 0, 0}, end{0, 0, 0}, predicted{0, 0, 0};  // mm, patient frame
  // Distance below the start surface (mm, >= 0) and the surface's outward unit normal there (the
  // gradient of the start labels' signed distance); has_surface false when no start labels are known.
  double depth_mm = 0;
  Vec3d normal{0, 0, 0};
  bool has_surface = false;
};

// The least-squares affine map q = A p + t of `from` onto `to` (rows of A, then t, as a 3 x 4
// matrix). Throws InputError (naming `what`) for fewer than 4 points or points on one plane.
using Affine = std::array<std::array<double, 4>, 3>;
Affine fit_affine(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, const std::string& what);
Vec3d apply_affine(const Affine& a, const Vec3d& p);

// The mean distance (mm) left when each component of to - from is fitted, in least squares, by a
// polynomial of total degree `degree` (1: affine, 4 terms; 2: 10; 3: 20) in the centred, scaled
// start coordinates: how rich a field the motion needs. Throws InputError (naming `what`) with fewer
// than three points per term.
double polynomial_fit_residual(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, int degree, const std::string& what);

// The decomposition above as JSON (mm): per axis true and predicted mean, SD, the regression slope
// of the predicted on the true displacement and their correlation; the mean error vector and the
// error once it is removed; the residual of the best affine fit of the true motion and of the
// prediction corrected by its best affine map; the residual of the best polynomial fits of the true
// motion of degree 1 to 3 (where there are enough points); the normal / tangential split of the points within
// `surface_band_mm` of the start surface; the error in depth bins of `depth_bin_mm`.
nlohmann::json analyse_landmarks(const std::vector<LandmarkSample>& s, double surface_band_mm, double depth_bin_mm);

}  // namespace lungmps
