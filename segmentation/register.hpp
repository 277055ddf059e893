#pragma once
// Deformable registration of two CTs of one patient (start -> end), inside the lungs: the
// displacement field u on the start CT's grid, in mm in the patient (LPS) frame, such that the
// tissue at a start point X lies at X + u(X) in the end CT (ITK's convention for the fixed image:
// start(X) ~ end(X + u(X))). Multi-resolution diffeomorphic demons (Vercauteren et al.,
// NeuroImage 45 (2009) S61) with symmetric (ESM) forces, on the CTs with everything outside each
// lung mask (dilated by a margin) set to soft tissue, so that the pleura is a strong edge and the
// chest wall's own motion does not drag the lung (sliding at the pleura); the end CT is histogram
// matched to the start CT first (the lungs are less dense at inspiration). ITK lives in
// register.cpp only.
#include <array>
#include <functional>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "particles/grid.hpp"

namespace lungmps::seg {

struct RegisterParams {
  int levels = 3;                               // multi-resolution levels (each halves the grid)
  std::vector<long> iterations = {80, 60, 30};  // demons iterations per level, coarse to fine
  double field_sigma_voxels = 1.5;              // Gaussian regularisation of the field (diffusion-like)
  double update_sigma_voxels = 0.0;             // ... of each update (fluid-like; 0: off)
  double max_step_voxels = 2.0;                 // largest update length per iteration
  double mask_margin_mm = 4;                    // each lung mask grown by this before masking the CT
  double outside_hu = -124;                     // value outside the masks (soft tissue of a clipped CT)
  bool histogram_match = true;
  double sdf_clamp_mm = 20;  // masks only: the signed distances registered are clamped to +-this
};
RegisterParams read_register_params(ConfigReader& r);

struct RegisterResult {
  VectorVolume u_mm;  // on the start CT's grid
  std::vector<double> level_seconds;
  std::vector<double> level_rms_change;                                // the demons' RMS change at the end of each level
  double mean_abs_intensity_before = 0, mean_abs_intensity_after = 0;  // |start - end| inside the start mask
};

using RegisterInfoFn = std::function<void(const std::string&)>;

// start_mask / end_mask: the lungs (non-zero) of each CT, on that CT's grid; empty volumes: no masking.
RegisterResult register_ct(const CtVolume& start, const CtVolume& end, const LabelVolume& start_mask, const LabelVolume& end_mask,
                           const RegisterParams& p, const RegisterInfoFn& info);

// Masks only (no CTs): the demons on the two masks' signed distance maps (clamped to
// +-sdf_clamp_mm), so that each surface and the layers beneath it map onto the end's without
// folding; the field carries the surface's motion but not the sliding along it, which a mask does
// not show. mean_abs_intensity_* is then the |distance difference| (mm) in the 5 mm band around the
// start surface. The end mask may lie on another grid.
RegisterResult register_masks(const LabelVolume& start_mask, const LabelVolume& end_mask, const RegisterParams& p,
                              const RegisterInfoFn& info);

}  // namespace lungmps::seg
