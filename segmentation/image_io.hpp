#pragma once
// Image input and output (the only place besides itk_ops.cpp that includes ITK headers).
// Frames (origin, spacing, direction) are kept exactly as ITK reads them: millimetres, LPS.
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "particles/grid.hpp"

namespace lungmps::seg {

struct CtReadInfo {
  std::string kind;                    // "dicom" or "volume"
  std::string series_uid;              // DICOM only
  std::string modality;                // DICOM only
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
void write_dicom_series(const std::string& dir, const CtVolume& v, const std::string& series_uid = "", const std::string& modality = "CT");

// The same with more say: the study and frame-of-reference UIDs (several series of one 4D-CT share
// them), the slice files' name prefix (several series in one folder) and extra tags ("gggg|eeee" ->
// value, e.g. the series description and the temporal position of a phase).
struct DicomSeriesSpec {
  std::string series_uid, study_uid, frame_uid;  // empty: new ones
  std::string modality = "CT";
  std::string file_prefix = "slice_";
  std::vector<std::pair<std::string, std::string>> tags;
};
void write_dicom_series(const std::string& dir, const CtVolume& v, const DicomSeriesSpec& spec);

// A 4-D CT (a breathing cycle's phases): a 4-D NIfTI / MetaImage / NRRD volume (the fourth axis the
// phases, in order), or one DICOM folder holding one series per phase, ordered by the first phase tag
// every series has: (0020,9245) Nominal Percentage of Respiratory Phase, (0020,9241) Nominal
// Percentage of Cardiac Phase, (0020,0100) Temporal Position Identifier, (0020,9128) Temporal
// Position Index, a percentage in the Series Description (0008,103E) ("T=50%", "Gated 50.0 %"),
// (0018,1060) Trigger Time. Headers only; refuses (naming the file or series) a 3-D volume, one
// series, series no tag orders, two phases with the same value, or phases of different grids.
struct PhaseEntry {
  std::string source;              // "volume K of N along axis 4", or the series' UID and description
  std::string series_uid;          // DICOM only
  double order_value = 0;          // the ordering tag's value (the 4-D volume: K)
  std::string series_id;           // DICOM only: the reader's series identifier (the UID and its details)
  std::vector<std::string> files;  // DICOM only: the series' slice files (read_phases reads them, no second scan)
};
struct PhaseScan {
  std::string kind;                // "4d-volume" or "dicom-series"
  std::string order_by;            // the tag (or "the fourth axis") the phases are ordered by
  std::vector<PhaseEntry> phases;  // in order
};
PhaseScan scan_phases(const std::string& path);
// Reads every phase (in the scan's order), calling `each(k, volume)` one at a time so that a
// 10-phase DICOM folder is never held in memory at once (a 4-D volume file is read whole).
void read_phases(const std::string& path, const PhaseScan& scan, const std::function<void(std::size_t, const CtVolume&)>& each);
// Writes the phases as one 4-D volume (.nii.gz, .mha, .nrrd): the fourth axis the phases,
// `phase_spacing` apart (e.g. seconds of the cycle).
void write_ct_4d(const std::string& path, const std::vector<CtVolume>& phases, double phase_spacing = 1.0);

}  // namespace lungmps::seg
