// lungmps-segment: thorax CT (DICOM folder, NIfTI, MetaImage, NRRD) -> label map
// (0 background, 1 right lung, 2 left lung, 3 airways, 4 tumor).
#include <optional>

#include "particles/error.hpp"
#include "particles/format.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/report/png.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/rtstruct.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/lung_split.hpp"
#include "segmentation/reorient.hpp"
#include "segmentation/segment_lungs.hpp"

using namespace lungmps;

namespace {
// The .mha copy is for ParaView, whose MetaImage reader ignores the direction: the same voxels on a
// grid of identity direction, where the particles and surfaces lie (the .nii.gz keeps the CT's frame).
LabelVolume for_viewers(const std::string& name, const LabelVolume& v) { return seg::is_metaimage(name) ? seg::identity_direction(v) : v; }
}  // namespace

int main(int argc, char** argv) {
  seg::SegmentParams p;
  StageDef def;
  def.name = "segment";
  def.summary = "segment a thorax CT into lungs, airways and tumor";
  def.description =
      "Segments a thorax CT into DIR/labels.nii.gz (uint8: 0 background, 1 right lung, 2 left lung, 3 airways,\n"
      "4 tumor; DIR/labels.mha the same for ParaView) and DIR/segment.json (volumes in ml, centroids and bounding boxes in mm, thresholds, "
      "timings).\n"
      "The CT's physical frame (origin, spacing, direction; LPS mm) is kept.";
  def.options = {{"ct", "PATH", "DICOM series folder, or a .nii/.nii.gz/.mha/.mhd/.nrrd volume (or --labels)", false},
                 {"labels", "FILE",
                  "a lung label map instead of a CT (e.g. Learn2Reg's masks): checked and written as the stage's labels, both "
                  "lungs given as one label split into right (1) and left (2) by their bodies",
                  false},
                 {"series", "UID", "pick one series of a DICOM folder that holds several", false},
                 StageOption::numbers("tumor-seed", "X,Y,Z", "a point inside the tumor (mm, the CT's physical frame)", 3, Range::any()),
                 {"tumor-mask", "FILE", "a tumor mask, resampled into the CT frame", false},
                 {"tumor-rtstruct", "FILE",
                  "the tumor from a DICOM RTSTRUCT drawn on this CT (its contours rasterised into the CT's grid; the Frame of Reference "
                  "must be the CT's)",
                  false},
                 {"roi", "NAME", "the RTSTRUCT's ROI to take as the tumor (default: the only ROI, or the only one named *GTV*)", false},
                 StageOption::numbers("overview-at", "X,Y,Z", "centre of the quick-look slices (default: the tumor, else the right lung)",
                                      3, Range::any())};
  def.read_params = [&](ConfigReader& r) { p = seg::read_segment_params(r); };
  def.run = [&](StageContext& ctx) {
    if (ctx.has("ct") == ctx.has("labels")) throw UsageError("give --ct PATH or --labels FILE (one of them)");
    if (ctx.has("labels")) {
      const std::string lp = ctx.arg("labels");
      ctx.add_input("labels", lp);
      const auto sp = seg::split_lung_label(seg::read_labels(lp), lp);
      if (sp.split)
        ctx.log.info(lp + ": both lungs were label 1; split " +
                     (sp.joined ? "at their contact (they touch; parted by eroding " + format_number(sp.erosion_mm) + " mm)"
                                : std::string("by their bodies")) +
                     " into the right lung (1, " + format_number(sp.right_ml, 5) + " ml) and the left lung (2, " +
                     format_number(sp.left_ml, 5) + " ml)");
      if (sp.one_body)
        ctx.log.warn(lp + ": label 1 is one body (" + format_number(sp.right_ml, 5) +
                     " ml) that no erosion up to 30 mm parts into two lungs side by side: kept as one label (a mask of one lung)");
      for (const char* f : {"labels.nii.gz", "labels.mha"}) {
        write_atomic(ctx.output(f), [&](const std::string& t) { seg::write_labels(t, for_viewers(f, sp.labels)); });
        ctx.add_output(f);
      }
      ctx.results = {{"labels", seg::label_report(sp.labels)},
                     {"lungs_split", sp.split},
                     {"lungs_touched", sp.joined},
                     {"split_erosion_mm", sp.joined ? nlohmann::json(sp.erosion_mm) : nlohmann::json(nullptr)},
                     {"one_body", sp.one_body}};
      return;
    }
    const std::string ct_path = ctx.arg("ct");
    ctx.add_input("ct", ct_path);
    seg::CtReadInfo info;
    const auto ct = seg::read_ct(ct_path, ctx.arg_or("series", ""), &info);
    const auto& g = ct.grid;
    ctx.log.info("CT " + ct_path + " (" + info.kind + "): " + std::to_string(g.size[0]) + " x " + std::to_string(g.size[1]) + " x " +
                 std::to_string(g.size[2]) + ", spacing " + std::to_string(g.spacing[0]) + " x " + std::to_string(g.spacing[1]) + " x " +
                 std::to_string(g.spacing[2]) + " mm");
    const double read_s = ctx.log.elapsed_s();

    std::optional<Vec3d> seed;
    if (ctx.has("tumor-seed")) {
      const auto v = ctx.numbers("tumor-seed");
      seed = Vec3d{v[0], v[1], v[2]};
    }
    LabelVolume tumor_mask;
    if (int(bool(seed)) + int(ctx.has("tumor-mask")) + int(ctx.has("tumor-rtstruct")) > 1)
      throw UsageError("--tumor-seed, --tumor-mask and --tumor-rtstruct exclude each other");
    if (ctx.has("roi") && !ctx.has("tumor-rtstruct")) throw UsageError("--roi names an ROI of --tumor-rtstruct");
    if (ctx.has("tumor-mask")) {
      ctx.add_input("tumor_mask", ctx.arg("tumor-mask"));
      tumor_mask = seg::resample_nearest(seg::read_labels(ctx.arg("tumor-mask")), g);
    }
    if (ctx.has("tumor-rtstruct")) {
      // The GTV as a planning system drew it: its contours on this CT's slices, in its frame.
      const std::string rp = ctx.arg("tumor-rtstruct");
      ctx.add_input("tumor_rtstruct", rp);
      const auto rs = seg::read_rtstruct(rp);
      const auto& roi = seg::select_roi(rs, ctx.arg_or("roi", ""), rp);
      if (info.kind == "dicom" && !info.frame_of_reference_uid.empty() && roi.frame_of_reference_uid != info.frame_of_reference_uid)
        throw InputError(rp + ": ROI '" + roi.name + "' lies in Frame of Reference " + roi.frame_of_reference_uid + ", the CT " + ct_path +
                         " in " + info.frame_of_reference_uid + " (an RTSTRUCT of another scan)");
      if (info.kind != "dicom" || info.frame_of_reference_uid.empty())
        ctx.log.warn(rp + ": the CT " +
                     (info.kind != "dicom" ? std::string("is not a DICOM series") : std::string("has no Frame of Reference UID")) +
                     ", so the RTSTRUCT's Frame of Reference cannot be checked against it");
      try {
        tumor_mask = seg::rasterize_roi(roi, g);
      } catch (const InputError& e) { throw InputError(rp + ": " + e.what()); }
      std::size_t nv = 0;
      for (auto v : tumor_mask.data) nv += v;
      if (!nv) throw InputError(rp + ": ROI '" + roi.name + "' covers no voxel centre of the CT " + ct_path);
      ctx.log.info("tumor from " + rp + ", ROI '" + roi.name + "': " + std::to_string(roi.contours.size()) + " contours, " +
                   std::to_string(double(nv) * g.voxel_volume_mm3() / 1000.0) + " ml");
    }
    auto res = seg::segment_thorax(ct, p, seed, ctx.has("tumor-mask") || ctx.has("tumor-rtstruct") ? &tumor_mask : nullptr,
                                   [&](const std::string& m) { ctx.log.info(m); });
    for (const auto& n : res.notes) ctx.log.warn(n);
    // NIfTI for 3D Slicer, ITK-SNAP and the other stages; a MetaImage copy for ParaView, which has
    // no NIfTI reader of its own (its plugin misplaces the volume) and opens .mha in the same frame.
    for (const char* f : {"labels.nii.gz", "labels.mha"}) {
      write_atomic(ctx.output(f), [&](const std::string& t) { seg::write_labels(t, for_viewers(f, res.labels)); });
      ctx.add_output(f);
    }
    // Quick look: axial, coronal and sagittal slices through the lungs (or the tumor) with outlines.
    {
      Vec3d centre = g.to_physical(0.5 * double(g.size[0] - 1), 0.5 * double(g.size[1] - 1), 0.5 * double(g.size[2] - 1));
      const auto rep = seg::label_report(res.labels);
      if (rep.contains("tumor")) centre = rep["tumor"]["centroid_mm"].get<Vec3d>();
      else if (rep.contains("right_lung")) centre = rep["right_lung"]["centroid_mm"].get<Vec3d>();
      if (ctx.has("overview-at")) {
        const auto v = ctx.numbers("overview-at");
        centre = {v[0], v[1], v[2]};
      }
      const auto img = ct_label_montage(&ct, &res.labels, centre, std::min(1.0, g.spacing[0]));
      write_atomic(ctx.output("segment_overview.png"), [&](const std::string& t) { write_png(t, img); });
      ctx.add_output("segment_overview.png");
    }

    nlohmann::json timings = {{"read_s", read_s}};
    for (const auto& [k, v] : res.timings_s) timings[k + "_s"] = v;
    ctx.results = {{"ct",
                    {{"kind", info.kind},
                     {"series_uid", info.series_uid},
                     {"slices", info.slices},
                     {"size", g.size},
                     {"spacing_mm", g.spacing},
                     {"origin_mm", g.origin},
                     {"direction", g.direction}}},
                   {"labels", seg::label_report(res.labels)},
                   {"tumor", {{"found", res.tumor_found}, {"method", res.tumor_method}}},
                   {"thresholds_hu",
                    {{"air", res.air_threshold_hu},
                     {"outside_air", res.outside_air_hu},
                     {"airway", res.airway_threshold_hu},
                     {"airway_offset", res.airway_offset_hu},
                     {"auto", p.auto_air_threshold && p.auto_outside_air}}},
                   {"histogram_hu",
                    {{"otsu", res.intensities.otsu_hu},
                     {"air_peak", res.intensities.air_peak_hu},
                     {"air_peak_found", res.intensities.air_peak_found},
                     {"lung_peak", res.intensities.lung_peak_hu},
                     {"lung_peak_found", res.intensities.lung_peak_found},
                     {"tissue_peak", res.intensities.tissue_peak_hu}}},
                   {"trachea_seed_mm", res.trachea_seed_mm},
                   {"lungs_were_joined", res.lungs_were_joined},
                   {"notes", res.notes},
                   {"timings", timings}};
    if (!res.tumor_found) ctx.log.info("no tumor written: " + std::string(res.notes.empty() ? "" : res.notes.back()));
  };
  return run_stage(def, argc, argv);
}
