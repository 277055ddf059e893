#pragma once
// DICOM RT Structure Sets (RTSTRUCT): the regions of interest a planning system draws (a GTV, the
// lungs), read with GDCM and rasterised into a CT's grid, and written from label maps for a planning
// system to import.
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
  std::string frame_of_reference_uid;        // the ROI's own (3006,0024), else the set's
  std::vector<std::vector<Vec3d>> contours;  // closed planar polygons, mm (LPS)
};

struct RtStructureSet {
  std::string frame_of_reference_uid;  // (3006,0010) > (0020,0052), the first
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

// The CT series an RTSTRUCT refers to, as a planning system matches it: its study, series and
// Frame of Reference, its patient, and each slice's SOP instance with its position along the slice
// normal (mm).
struct DicomSeriesRef {
  std::string study_uid, series_uid, frame_of_reference_uid, sop_class_uid;
  std::string patient_name, patient_id, patient_birth_date, patient_sex, study_date, study_time, study_id, accession_number,
      referring_physician;
  Vec3d normal{0, 0, 1};                               // the slices' normal (row x column direction)
  std::vector<std::pair<std::string, double>> slices;  // SOP Instance UID, position along the normal
};

// The series of the DICOM files in `dir` (with `series_uid`, that one; else the only one). Throws
// InputError naming the folder where it holds no series, several without a UID, or a slice lacks
// its position.
DicomSeriesRef read_series_ref(const std::string& dir, const std::string& series_uid = "");

// The closed planar contours of label `l` of a label map, slice by slice (the map's third index):
// the boundary between its voxels and the others, along the voxel edges (corners in the patient
// frame, mm), one polygon per boundary loop (an inner loop is a hole). Rasterised back by voxel
// centres (even-odd), they give the same voxels.
std::vector<std::vector<Vec3d>> label_contours(const LabelVolume& v, std::uint8_t l);

// Writes an RTSTRUCT (DICOM RT Structure Set Storage, explicit VR little endian) of `rois` that
// references `ref` (Frame of Reference, study, series, and the slice each contour lies on), with
// `label` as its Structure Set Label (at most 16 characters) and `description`. Throws InputError
// where a contour lies on none of the series' slices (within half the slice spacing).
void write_rtstruct(const std::string& path, const std::vector<RtRoi>& rois, const DicomSeriesRef& ref, const std::string& label,
                    const std::string& description);

}  // namespace lungmps::seg
