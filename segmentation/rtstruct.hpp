#pragma once
// DICOM RT Structure Sets (RTSTRUCT): the regions of interest a planning system draws (a GTV, the
// lungs), read with GDCM, and rasterised into a CT's grid.
//
// A structure set holds, per ROI, closed planar contours in the patient frame (mm; DICOM's patient
// coordinates are LPS, the frame ITK reads CTs in), usually one or more per axial slice; a contour
// inside another on the same slice is a hole. The structure set names the Frame of Reference its
// contours live in, which must be the CT's.
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct RtRoi {
  int number = 0;
  std::string name;
  std::string frame_of_reference_uid;         // the ROI's own (3006,0024), else the set's
  std::vector<std::vector<Vec3d>> contours;   // closed planar polygons, mm (LPS)
};

struct RtStructureSet {
  std::string frame_of_reference_uid;         // (3006,0010) > (0020,0052), the first
  std::vector<RtRoi> rois;
};

// Reads an RTSTRUCT file; throws InputError naming the file where it is not one (not DICOM, another
// modality, no ROI) or a contour is malformed.
RtStructureSet read_rtstruct(const std::string& path);

// The ROI called `name` (case-insensitive); with an empty name the only ROI, or the only one whose
// name contains "GTV". Throws InputError naming the file and listing the ROI names otherwise.
const RtRoi& select_roi(const RtStructureSet& rs, const std::string& name, const std::string& path);

// The voxels of `g` whose centres lie inside the ROI (even-odd rule per slice, so that holes drawn
// as inner contours stay empty): 1 inside, 0 outside. A contour that does not lie in one slice of
// the grid (within 0.3 voxel) is an InputError naming the ROI.
LabelVolume rasterize_roi(const RtRoi& roi, const ImageGrid& g);

}  // namespace lungmps::seg
