// What lungmps-compare hands to other tools from the deformation (pipeline/compare_report.hpp).
#include "pipeline/compare/compare_report.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "pipeline/compare/compare_ops.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "segmentation/metrics.hpp"

namespace lungmps {

LabelVolume export_deformation(nlohmann::json& rep, const DeformationExport& rq, const ExportSink& sink) {
  const LabelVolume& start = rq.start;
  if (rq.frame_ct && rq.start_ct.empty()) throw UsageError("--frame-ct needs --start-ct (the CT to deform)");
  sink.progress(0.0, "compare: warping the start labels and the pull-back field");
  const auto deformation = deform_labels(start, rq.end ? rq.end->grid : start.grid, rq.field);
  const VectorVolume& back = deformation.back;
  const LabelVolume& back_defined = deformation.back_defined;
  LabelVolume sim = deformation.labels;
  sink.vector("displacement_forward_mm.mha", deformation.forward);
  sink.labels("displacement_forward_mask.nii.gz", deformation.forward_defined);
  CtVolume ct0;  // the start CT, when given
  if (!rq.start_ct.empty()) {
    sink.progress(0.4, "compare: the deformed start CT");
    sink.input("start_ct", rq.start_ct);
    seg::CtReadInfo info;
    ct0 = sink.read_ct(rq.start_ct, &info);
    if (info.kind == "dicom") {
      // The start CT is a DICOM series: the lungs and tumor at the start and at the simulated
      // end state as RT Structure Sets that reference it (its slices, Frame of Reference and
      // study), for a planning system; contours on the series' own slices (the deformed labels
      // taken onto the start grid), ROIs named as TG-263 does.
      sink.progress(0.3, "compare: RTSTRUCTs of the start and simulated state");
      const auto ref = sink.read_series_ref(rq.start_ct, info.series_uid);
      const LabelVolume sim_on_start = seg::resample_nearest(sim, start.grid);
      if (!(start.grid.size == ct0.grid.size))
        throw InputError(rq.start_labels_file + ": not on the grid of the start CT " + rq.start_ct + " (the RTSTRUCT's slices)");
      const std::pair<const char*, const LabelVolume*> sets[] = {{"rtstruct_start.dcm", &start}, {"rtstruct_simulated.dcm", &sim_on_start}};
      for (const auto& [file, v] : sets) {
        const bool is_start = std::string(file) == "rtstruct_start.dcm";
        const auto rois = rtstruct_rois(*v);
        sink.rtstruct(
            file, rois, ref, is_start ? "lungmps start" : "lungmps sim",
            is_start ? "lungmps: lungs and tumor at the start (segmented)" : "lungmps: lungs and tumor at the simulated end state");
      }
      sink.info("RTSTRUCTs referencing series " + ref.series_uid + " (" + std::to_string(ref.slices.size()) +
                " slices): rtstruct_start.dcm, rtstruct_simulated.dcm");
    }
    const CtVolume warped = pull_ct_back(ct0, back, back_defined);
    sink.ct("deformed_start_ct.nii.gz", warped);
    if (!rq.end_ct.empty()) {
      sink.input("end_ct", rq.end_ct);
      const CtVolume ct1 = sink.read_ct(rq.end_ct, nullptr);
      if (!(ct1.grid.size == warped.grid.size))
        throw InputError(rq.end_ct + ": its grid (" + std::to_string(ct1.grid.size[0]) + " x " + std::to_string(ct1.grid.size[1]) + " x " +
                         std::to_string(ct1.grid.size[2]) + ") is not the end labels' grid");
      // Before: the start CT where it lies on the end grid (no motion); after: deformed.
      const CtVolume unmoved = pull_ct_back(ct0, VectorVolume(ct1.grid, {0.f, 0.f, 0.f}), LabelVolume(ct1.grid));
      const auto before = ct_similarity(unmoved, ct1, *rq.end), after = ct_similarity(warped, ct1, *rq.end);
      rep["ct_similarity"] = {{"region", "the end labels' lungs (1, 2)"},
                              {"voxels", after.n},
                              {"ncc_before", before.ncc},
                              {"ncc_after", after.ncc},
                              {"mean_abs_hu_difference_before", before.mean_abs},
                              {"mean_abs_hu_difference_after", after.mean_abs}};
      sink.info("the start CT against the end CT inside the end lungs: NCC " + mm(before.ncc) + " -> " + mm(after.ncc) +
                " deformed, mean |HU difference| " + mm(before.mean_abs) + " -> " + mm(after.mean_abs));
    }
  }
  for (const char* f : {"deformed_start_labels.nii.gz", "deformed_start_labels.mha"}) { sink.labels(f, sim); }
  if (rq.frame_labels || rq.frame_ct) {
    // The same for every frame asked for (rq.frames: frame_NNNNNN.vtu, in order).
    const auto& frames = rq.frames;
    for (std::size_t f = 0; f < frames.size(); ++f) {
      sink.progress(0.1 * double(f) / double(frames.size()),
                    "compare: deformed labels / CT of frame " + std::to_string(f + 1) + "/" + std::to_string(frames.size()));
      const Deformation df = deform_labels(start, sim.grid, rq.state_field(frames[f].string()));
      const std::string number = frames[f].stem().string().substr(6);
      if (rq.frame_labels) {
        const std::string name = "frames/deformed_labels_" + number + ".nii.gz";
        sink.labels(name, df.labels);
      }
      if (rq.frame_ct) {
        // Each frame's CT by its own pull-back field, as deformed_start_ct.nii.gz is by the end state's.
        const std::string name = "frames/deformed_ct_" + number + ".nii.gz";
        const CtVolume cf = pull_ct_back(ct0, df.back, df.back_defined);
        sink.ct(name, cf);
      }
    }
    sink.info(std::string("deformed ") + (rq.frame_labels ? "labels" : "") + (rq.frame_labels && rq.frame_ct ? " and " : "") +
              (rq.frame_ct ? "CT" : "") + " of " + std::to_string(frames.size()) + " frames in frames/");
  }
  sink.vector("displacement_pullback_mm.mha", back);
  sink.labels("displacement_pullback_mask.nii.gz", back_defined);
  return sim;
}

}  // namespace lungmps
