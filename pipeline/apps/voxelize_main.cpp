// lungmps-voxelize: label map -> particles on a uniform lattice (DIR/particles.vtu).
#include <algorithm>
#include <cmath>

#include "particles/error.hpp"
#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/morphology.hpp"
#include "segmentation/metrics.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  StageDef def;
  def.name = "voxelize";
  def.summary = "fill a label map with particles on a lattice";
  def.description =
      "Turns a label map into particles on a uniform lattice of spacing S in the image's physical frame\n"
      "(DIR/particles.vtu: vertex cells with id, label, volume_mm3, surface, normal, depth_mm; opens in ParaView).\n"
      "A particle's label is the label at its lattice cell centre (--label-rule centre, default) or the most\n"
      "frequent label among the voxels in its cell (--label-rule majority). Normals come from the gradient of\n"
      "the smoothed signed distance of the kept mask. Markers are stored as interpolation weights.";
  using O = StageOption;
  def.options = {
      {"labels", "FILE", "label map (NIfTI, MetaImage, NRRD; lungmps-segment's labels.nii.gz)", true},
      O::number("spacing-mm", "S", "lattice spacing in mm", 5, Range::positive()),
      O::integers("keep", "L1,L2,..", "labels to turn into particles (default: every non-zero label but 3, airways)", 1, 255),
      O::choice("label-rule", "RULE", "a particle's label: the label at its cell centre, or the most frequent in its cell", "centre",
                {"centre", "majority"}),
      {"markers", "FILE", "CSV name,x_mm,y_mm,z_mm in the image's physical frame", false},
      {"open", "SIDES",
       "sides where the scan cut the tissue (superior, inferior, left, right, anterior, posterior; comma-separated): surface particles "
       "there are marked open (surface = 2) and get no surface load or pull",
       false},
      O::choice("image-border", "open|closed",
                "tissue reaching the edge of the image: open (the scan cut it: surface = 2, no surface load or pull) or closed (an "
                "ordinary surface)",
                "open", {"open", "closed"}),
      O::number("open-depth-mm", "D", "how far below the extreme of an open side its surface counts as cut (default one spacing)", nullptr,
                Range::positive()),
      O::integer(
          "drop-thin", "N",
          "drop nodes one site thick along N or more lattice axes, repeatedly (2: lines and lone points, 1: sheets too, 0: keep all)", 0, 0,
          3),
      {"ct", "PATH",
       "the start CT the labels came from (DICOM folder or volume): each particle gets its cell's HU (point array hu; the CT smoothed over "
       "half a spacing), for a scene material's ct_stiffness_exponent",
       false},
      O::choice("superior", "auto|+z|-z",
                "which way the patient's superior lies: auto (+z, as LPS says, unless the lungs' apex and base domes both say -z: then -z "
                "with a warning), +z or -z; a scene's top and bottom, and --open superior/inferior, follow it",
                "auto", {"auto", "+z", "-z"}),
      O::flag("allow-upsample", "allow a spacing finer than the voxels"),
      O::integer("max-particles", "N", "the most particles a run may make (raise it for a finer lattice)", 20000000, 1, 4000000000L)};
  def.run = [&](StageContext& ctx) {
    const std::string lp = ctx.arg("labels");
    ctx.add_input("labels", lp);
    VoxelizeOptions opt;
    opt.spacing_mm = ctx.number("spacing-mm");
    const std::string rule = ctx.text("label-rule");
    opt.rule = rule == "majority" ? LabelRule::majority : LabelRule::centre;
    if (ctx.has("open")) opt.open = parse_open_sides(ctx.arg("open"));
    opt.border_open = ctx.text("image-border") == "open";
    if (ctx.has("open-depth-mm")) {
      if (!ctx.has("open")) throw UsageError("--open-depth-mm needs --open");
      opt.open_depth_mm = ctx.number("open-depth-mm");
    }
    opt.thin_axes = int(ctx.integer("drop-thin"));
    const auto labels = seg::read_labels(lp);
    const auto& g = labels.grid;
    std::vector<std::size_t> count(256, 0);
    for (auto l : labels.data) ++count[l];
    std::string present;
    for (int l = 1; l < 256; ++l)
      if (count[std::size_t(l)]) present += (present.empty() ? "" : ",") + std::to_string(l);
    if (ctx.has("keep")) {
      for (long k : ctx.integers("keep")) {
        if (!count[std::size_t(k)])
          throw UsageError("--keep: label " + std::to_string(int(k)) + " is absent from " + lp +
                           " (present: " + (present.empty() ? "none" : present) + ")");
        opt.keep.push_back(std::uint8_t(k));
      }
    }
    // The frame is checked, not trusted (seg::check_frame): left/right from the lungs' centroids,
    // superior from their apex and base.
    const auto fc = seg::check_frame(labels, ctx.text("superior"), lp, [&](const std::string& m) { ctx.log.warn(m); });
    const double superior_z = fc.superior_z;
    const nlohmann::json frame_check = fc.record;
    nlohmann::json hu_summary = nullptr;
    if (superior_z < 0)
      for (auto& d : opt.open) d[2] = -d[2];  // --open superior / inferior follow the anatomy
    const double vmin = std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
    if (opt.spacing_mm < vmin - 1e-9 && !ctx.has("allow-upsample"))
      throw UsageError("--spacing-mm " + std::to_string(opt.spacing_mm) + " is finer than the voxels of " + lp + " (" +
                       std::to_string(vmin) + " mm); add --allow-upsample to do it anyway");
    LabelVolume kept(g);
    std::size_t kept_vox = 0;
    for (std::size_t i = 0; i < labels.data.size(); ++i) {
      const bool k = kept_label(labels.data[i], opt.keep);
      kept.data[i] = k;
      kept_vox += k;
    }
    if (!kept_vox) throw InputError(lp + ": the kept labels are empty (present: " + (present.empty() ? "none" : present) + ")");
    const double kept_ml = double(kept_vox) * g.voxel_volume_mm3() / 1000.0;
    const double expected = kept_ml * 1000.0 / std::pow(opt.spacing_mm, 3);
    const double max_particles = double(ctx.integer("max-particles"));
    if (expected > max_particles)
      throw UsageError("about " + std::to_string(long(expected)) + " particles at " + std::to_string(opt.spacing_mm) +
                       " mm exceed the limit of " + std::to_string(long(max_particles)) + " (raise it with --max-particles N)");
    ctx.log.info("labels " + lp + ": kept " + std::to_string(kept_ml) + " ml; lattice " + std::to_string(opt.spacing_mm) + " mm, about " +
                 std::to_string(long(expected)) + " particles");
    // Normals from the smoothed signed distance of the kept mask.
    auto sdf = seg::gaussian_smooth(seg::surface_signed_distance_mm(kept), std::max(vmin, 0.5 * opt.spacing_mm));
    auto ps = voxelize(labels, opt, &sdf);
    ps.superior_z = superior_z;
    if (ctx.has("ct")) {
      // Each particle's HU: the CT smoothed over half a spacing (about its cell's mean), sampled
      // at the particle; the CT must cover the particles (it is the scan the labels came from).
      const std::string cp = ctx.arg("ct");
      ctx.add_input("ct", cp);
      const auto ct = seg::read_ct(cp);
      Volume<float> f(ct.grid);
      for (std::size_t i = 0; i < ct.data.size(); ++i) f.data[i] = float(ct.data[i]);
      const auto sm = seg::gaussian_smooth(f, 0.5 * opt.spacing_mm);
      ps.hu.resize(ps.size());
      std::size_t outside = 0;
      double lo = 1e300, hi = -1e300, mean = 0;
      for (std::size_t i = 0; i < ps.size(); ++i) {
        std::size_t lin;
        if (!ct.grid.nearest_voxel(ps.position(i), &lin)) ++outside;
        ps.hu[i] = float(sample_trilinear(sm, ps.position(i)));
        lo = std::min(lo, double(ps.hu[i]));
        hi = std::max(hi, double(ps.hu[i]));
        mean += ps.hu[i] / double(ps.size());
      }
      if (outside)
        throw InputError(cp + ": " + std::to_string(outside) + " of the " + std::to_string(ps.size()) +
                         " particles lie outside this CT (give the CT the labels were segmented from)");
      ctx.log.info("HU per particle from " + cp + ": mean " + std::to_string(mean) + ", range " + std::to_string(lo) + " to " +
                   std::to_string(hi));
      hu_summary = {{"ct", cp}, {"mean", mean}, {"min", lo}, {"max", hi}};
    }
    if (ps.size() == 0)
      throw InputError(lp + ": no particles at " + std::to_string(opt.spacing_mm) +
                       " mm (the kept labels are smaller than a lattice cell)");
    if (ctx.has("markers")) {
      ctx.add_input("markers", ctx.arg("markers"));
      std::vector<std::pair<std::string, Vec3d>> mk;
      for (const auto& p : read_points_csv(ctx.arg("markers"))) mk.push_back({p.name, p.p});
      attach_markers(ps, g, mk);
    }
    write_atomic(ctx.output("particles.vtu"), [&](const std::string& t) { write_particles_vtu(t, ps); });
    ctx.add_output("particles.vtu");

    auto summary = particle_summary(ps, labels, opt.spacing_mm);
    const double kept_ratio = summary["particle_volume_ml"].get<double>() / kept_ml;
    const auto surf = summary["surface_particles"].get<std::size_t>(), open = summary["open_surface_particles"].get<std::size_t>();
    summary.update({{"frame_check", frame_check},
                    {"hu", hu_summary},
                    {"open_sides", ctx.has("open") ? nlohmann::json(ctx.arg("open")) : nlohmann::json(nullptr)},
                    {"image_border", opt.border_open ? "open" : "closed"},
                    {"spacing_mm", opt.spacing_mm},
                    {"label_rule", rule},
                    {"kept_mask_volume_ml", kept_ml},
                    {"volume_ratio", kept_ratio}});
    ctx.results = summary;
    ctx.log.info(std::to_string(ps.size()) + " particles (" + std::to_string(surf) + " on the surface, " + std::to_string(open) +
                 " of them open), volume ratio " + std::to_string(kept_ratio));
  };
  return run_stage(def, argc, argv);
}
