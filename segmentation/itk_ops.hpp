#pragma once
// Classical ITK filters on plain volumes. All ITK template instantiation for segmentation lives in
// itk_ops.cpp and image_io.cpp, so the rest of the project compiles without ITK headers.
#include <cstdint>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct Components {
  Volume<std::uint32_t> labels;    // 0 background, 1 = largest, 2 = next, ...
  std::vector<std::size_t> sizes;  // voxels per component, sizes[0] = component 1
};
// Connected components of mask != 0 (face connectivity unless full), relabelled by size.
Components connected_components(const LabelVolume& mask, bool full_connectivity = false);

// Signed Euclidean distance to the boundary of mask != 0, in mm (physical spacing):
// negative inside, positive outside, measured between voxel centres (Maurer).
Volume<float> signed_distance_mm(const LabelVolume& mask);

// Fills cavities of mask != 0 that do not touch the image border (3-D).
LabelVolume fill_holes(const LabelVolume& mask);

// Binary median (majority) filter of radius r voxels per axis, to smooth a mask lightly.
LabelVolume binary_median(const LabelVolume& mask, int radius);

// Gaussian smoothing of a float volume (sigma in mm).
Volume<float> gaussian_smooth(const Volume<float>& v, double sigma_mm);

}  // namespace lungmps::seg
