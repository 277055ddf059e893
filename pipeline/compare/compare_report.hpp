#pragma once
// What lungmps-compare reports, as library code: each part adds its entry to report.json and hands
// what it writes beside it (CSV, plots, surfaces) to a sink, so that the stage main only reads the
// inputs and writes the files, and the parts are unit-tested on maps whose answers are known.
#include <array>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "particles/grid.hpp"
#include "particles/interpolate.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/compare/landmark_analysis.hpp"
#include "pipeline/compare/surfaces.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/rtstruct.hpp"

namespace lungmps {

struct ReportSink {
  std::function<void(const std::string& file, const std::string& text)> text;  // a CSV beside report.json
  std::function<void(const std::string& name, const std::string& svg)> plot;   // name.svg (and .png)
  std::function<void(const std::string& file, const Surface& s)> surface;      // a .vtp
  std::function<void(const std::string& key, const std::string& path)> input;  // provenance of a file read
  std::function<void(const std::string&)> info, warn;
};

// n, mean, sd, median, p95, max of a sample (null when empty).
nlohmann::json stats(std::vector<double> v);
std::string mm(double v);  // "%.2f", for log lines
// The label at a point (nearest voxel; 0 outside the grid).
std::uint8_t label_at(const LabelVolume& v, const Vec3d& p);

// "labels": per label (lungs, tumor) of the start map, its volume, extent and centroid at the start,
// simulated (`sim`, the deformed start labels) and end (`end`, optional) state, the simulated
// centroid's distance from the end labels' and their own shift (drift_findings judges them) and the Dice of the simulated and start labels
// against the end; "tumor": its volume change and centroid shift, simulated and end, and the error.
// A run that drifted against its targets: a lung whose simulated centroid ends farther than
// kDriftCentroidMm + kDriftCentroidFraction of its end labels' own shift from their centroid, or a
// landmark error above no motion's (rep as report_labels and report_landmarks fill it). One line
// each; empty: none.
inline constexpr double kDriftCentroidMm = 3.0, kDriftCentroidFraction = 0.25;
std::vector<std::string> drift_findings(const nlohmann::json& rep);

void report_labels(nlohmann::json& rep, const LabelVolume& start, const LabelVolume& sim, const LabelVolume* end, double superior_z,
                   const ReportSink& sink);

// Each label's start surface, the same mesh moved by the field (LR/AP/SI displacement per vertex;
// a vertex with no particle within the field's support takes the field extended from the nearest
// particles, counted and warned about), and the end surface: the mesh volumes and the surface
// distance between the moved and the end mesh both ways (signed per vertex: negative inside the end
// label); the SI displacement over the lung surface plotted.
void report_surfaces(nlohmann::json& rep, const LabelVolume& start, const LabelVolume* end, const DisplacementField& field,
                     const ReportSink& sink);

// "landmarks": each pair's error (start moved by the field against end) and its no-motion
// baseline, the points outside the particles and outside the start tissue, the error analysis
// (landmark_analysis.hpp: mean vector, affine fit, near-surface normal and tangential parts, per
// label); landmark_errors.csv and the plots. `source` names the files in errors.
void report_landmarks(nlohmann::json& rep, const std::vector<PointPair>& pairs, const DisplacementField& field, const LabelVolume* start,
                      const std::string& source, const ReportSink& sink);

// tumor_trajectory.csv's tumor rows (time, centroid displacement x y z, mm) and their plot over
// time (the seeds' Figs. 6 and 8 with the tumor as the marker), with the end CT's shift at the end
// where rep["tumor"] has it.
std::vector<std::array<double, 4>> report_tumor_track(nlohmann::json& rep, const std::string& path, const ReportSink& sink);

// "phases" of a run through phases (simulate.json's target_phases `tp`): at each phase's time the
// tumor's centroid shift against the phase's segmented tumor (read_labels(file)) and, with
// `lm_files`, the landmarks of that phase judged at its frame (state_field(frame path)); the
// hysteresis loops (compare_ops.hpp); phases.csv, tumor_cycle and tumor_loop plots.
void report_phases(nlohmann::json& rep, const nlohmann::json& tp, const std::string& simdir, const LabelVolume* start,
                   const std::vector<std::string>& lm_files, const std::vector<std::array<double, 4>>& track,
                   const std::function<DisplacementField(const std::string&)>& state_field,
                   const std::function<LabelVolume(const std::string&)>& read_labels, const ReportSink& sink);

// "markers": each measured trajectory (`source`) against the simulated one of the same name
// (markers.csv `simcsv`, or the tumor's centroid for "tumor" / "GTV"): RMSE and max error of the
// displacement, the simulated trajectory interpolated at the measured times; the plot.
void report_markers(nlohmann::json& rep, const MarkerSeries& measured, MarkerSeries simulated, const std::string& source,
                    const std::string& simcsv, const std::vector<std::array<double, 4>>& track, const ReportSink& sink);

// What a user takes to other tools from the deformation (the sink writes each file): the forward
// field on the start grid and its mask, the deformed start labels on the end grid (pulled back:
// no holes), the pull-back field (plastimatch warp --xf, ITK) and its mask; with the start CT, the
// deformed start CT and, where it is a DICOM series, RTSTRUCTs of the start and simulated state
// that reference it; with the end CT, the CT similarity inside the end lungs before and after
// ("ct_similarity"); the same labels and CT for each of `frames`. Returns the deformed labels.
struct DeformationExport {
  const LabelVolume& start;
  const LabelVolume* end;  // the grid of the deformed maps (else the start's)
  const DisplacementField& field;
  std::string start_labels_file, start_ct, end_ct;  // empty: no CT
  std::vector<std::filesystem::path> frames;        // frame_NNNNNN.vtu of the run, for frame_labels / frame_ct
  bool frame_labels = false, frame_ct = false;
  std::function<DisplacementField(const std::string&)> state_field;
};
struct ExportSink {
  std::function<void(const std::string& file, const LabelVolume&)> labels;
  std::function<void(const std::string& file, const VectorVolume&)> vector;
  std::function<void(const std::string& file, const CtVolume&)> ct;
  std::function<void(const std::string& file, const std::vector<seg::RtRoi>&, const seg::DicomSeriesRef&, const std::string& label,
                     const std::string& description)>
      rtstruct;
  std::function<CtVolume(const std::string& path, seg::CtReadInfo* info)> read_ct;
  std::function<seg::DicomSeriesRef(const std::string& dir, const std::string& series_uid)> read_series_ref;
  std::function<void(const std::string& key, const std::string& path)> input;
  std::function<void(double fraction, const std::string& what)> progress;
  std::function<void(const std::string&)> info;
};
LabelVolume export_deformation(nlohmann::json& rep, const DeformationExport& rq, const ExportSink& sink);

}  // namespace lungmps
