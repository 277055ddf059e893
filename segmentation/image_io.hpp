#pragma once
// Image input and output (the only place besides itk_ops.cpp that includes ITK headers).
// Frames (origin, spacing, direction) are kept exactly as ITK reads them: millimetres, LPS.
#include <string>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct CtReadInfo {
  std::string kind;          // "dicom" or "volume"
  std::string series_uid;    // DICOM only
  std::string modality;      // DICOM only
  std::string frame_of_reference_uid;  // DICOM only (0020,0052)
  std::size_t slices = 0;
  std::vector<std::string> notes;
};

// Reads a CT: a DICOM series folder (slices ordered by position; several series need series_uid)
// or a NIfTI / MetaImage / NRRD volume. Values are HU. Throws InputError naming the path.
CtVolume read_ct(const std::string& path, const std::string& series_uid = "", CtReadInfo* info = nullptr);

// Reads a label map (any integer-valued image with values 0..255); a non-integer image fails.
LabelVolume read_labels(const std::string& path);

// Writers; the format follows the extension (.nii.gz, .nii, .mha, .mhd, .nrrd).
void write_labels(const std::string& path, const LabelVolume& v);
void write_ct(const std::string& path, const CtVolume& v);
void write_float(const std::string& path, const Volume<float>& v);
// Vector images (.mha, .nii.gz, .nrrd): three float components per voxel (a displacement field in
// mm, patient frame); reading refuses another component count and non-finite values.
void write_vector(const std::string& path, const VectorVolume& v);
VectorVolume read_vector(const std::string& path);

// Writes a CT as a DICOM series, one file per slice (slice_0000.dcm ...), with the positions,
// orientation, spacing, series UID and modality tags a reader needs. For tests and for handing the
// phantom to DICOM tools; `series_uid` empty: a new one.
void write_dicom_series(const std::string& dir, const CtVolume& v, const std::string& series_uid = "",
                        const std::string& modality = "CT");

}  // namespace lungmps::seg
