// lungmps-register: start CT + end CT (+ their lung label maps) -> DIR/displacement.mha, the tissue
// displacement from start to end on the start CT's grid (mm, LPS; x + u(x) is where the tissue at x
// goes), for lungmps-simulate --target-displacement and for other tools.
#include <cmath>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"
#include "particles/voxelize.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/register.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  seg::RegisterParams p;
  StageDef def;
  def.name = "register";
  def.summary = "deformable registration of the end CT to the start CT inside the lungs";
  def.description =
      "Deformable registration of the end CT to the start CT inside the lungs (multi-resolution diffeomorphic\n"
      "demons, symmetric forces; outside each lung mask, grown by mask_margin_mm, the CT is set to soft tissue so\n"
      "that the pleura slides). Writes DIR/displacement.mha: a float vector image on the start CT's grid, mm in\n"
      "the patient (LPS) frame, u(x) such that the tissue at start point x lies at x + u(x) in the end CT (the\n"
      "fixed-image convention of ITK and plastimatch: start(x) ~ end(x + u(x))); DIR/register.json: timings,\n"
      "the mean |start - end| inside the start lungs before and after, and with --landmarks the field's own\n"
      "landmark error.";
  def.options = {
      {"start-ct", "PATH", "start (end-exhale) CT: DICOM folder or volume (without the CTs: the label maps are registered)", false},
      {"end-ct", "PATH", "end (end-inhale) CT", false},
      {"start-labels", "FILE", "lung labels of the start CT (lungmps-segment); without: no masking", false},
      {"end-labels", "FILE", "lung labels of the end CT", false},
      {"landmarks", "FILE", "CSV name,x0,y0,z0,x1,y1,z1 (mm): report the field's error at these points", false}};
  def.read_params = [&](ConfigReader& r) { p = seg::read_register_params(r); };
  def.run = [&](StageContext& ctx) {
    if (ctx.has("start-ct") != ctx.has("end-ct")) throw UsageError("--start-ct and --end-ct go together");
    if (ctx.has("start-labels") != ctx.has("end-labels"))
      throw UsageError("--start-labels and --end-labels go together (each CT masked by its own lungs)");
    const bool cts = ctx.has("start-ct");
    if (!cts && !ctx.has("start-labels")) throw UsageError("give --start-ct and --end-ct, or --start-labels and --end-labels, or all four");
    CtVolume start, end;
    if (cts) {
      ctx.add_input("start_ct", ctx.arg("start-ct"));
      ctx.add_input("end_ct", ctx.arg("end-ct"));
      start = seg::read_ct(ctx.arg("start-ct"));
      end = seg::read_ct(ctx.arg("end-ct"));
    }
    LabelVolume sm, em;
    auto lungs_of = [&](const std::string& opt, const CtVolume& ct) {
      ctx.add_input(opt, ctx.arg(opt));
      auto lab = seg::read_labels(ctx.arg(opt));
      if (cts && !lab.grid.same_geometry(ct.grid)) throw InputError(ctx.arg(opt) + ": not on the grid of its CT");
      std::size_t cnt = 0;
      for (auto& v : lab.data) cnt += (v = is_tissue(v)) != 0;
      if (!cnt) throw InputError(ctx.arg(opt) + ": no lung voxel (labels 1, 2 or 4)");
      return lab;
    };
    if (ctx.has("start-labels")) {
      sm = lungs_of("start-labels", start);
      em = lungs_of("end-labels", end);
    }
    const auto& g = cts ? start.grid : sm.grid;
    ctx.log.info("register: " + std::string(cts ? "CTs" : "label maps (signed distances)") + ", start grid " + std::to_string(g.size[0]) +
                 " x " + std::to_string(g.size[1]) + " x " + std::to_string(g.size[2]) + ", " + std::to_string(p.levels) + " levels");
    auto info = [&](const std::string& m) { ctx.log.info(m); };
    auto res = cts ? seg::register_ct(start, end, sm, em, p, info) : seg::register_masks(sm, em, p, info);
    write_atomic(ctx.output("displacement.mha"), [&](const std::string& t) { seg::write_vector(t, res.u_mm); });
    ctx.add_output("displacement.mha");
    double umax = 0, umean = 0, cnt = 0;
    for (std::size_t i = 0; i < res.u_mm.data.size(); ++i) {
      if (!sm.data.empty() && !sm.data[i]) continue;
      const auto& u = res.u_mm.data[i];
      const double l = std::sqrt(double(u[0]) * u[0] + double(u[1]) * u[1] + double(u[2]) * u[2]);
      umax = std::max(umax, l);
      umean += l;
      cnt += 1;
    }
    ctx.results = {{"levels_s", res.level_seconds},
                   {"levels_rms_change", res.level_rms_change},
                   {"displacement_in_lungs_mm", {{"mean", cnt ? umean / cnt : 0.0}, {"max", umax}}},
                   {"inputs_registered", cts ? "ct" : "label_maps"},
                   {cts ? "mean_abs_difference_hu" : "mean_abs_distance_difference_mm",
                    {{"before", res.mean_abs_intensity_before}, {"after", res.mean_abs_intensity_after}}}};
    ctx.log.info("register: mean |start - end| " + std::string(cts ? "in the start lungs " : "of the distances near the start surface ") +
                 std::to_string(res.mean_abs_intensity_before) + " -> " + std::to_string(res.mean_abs_intensity_after) +
                 (cts ? " HU" : " mm") + "; displacement mean " + std::to_string(cnt ? umean / cnt : 0.0) + " mm, max " +
                 std::to_string(umax) + " mm");
    if (ctx.has("landmarks")) {
      ctx.add_input("landmarks", ctx.arg("landmarks"));
      const auto pairs = read_point_pairs_csv(ctx.arg("landmarks"));
      double e = 0, b = 0;
      for (const auto& pp : pairs) {
        const auto u = sample_vector(res.u_mm, pp.a);
        double d2 = 0, b2 = 0;
        for (int a = 0; a < 3; ++a) {
          d2 += std::pow(pp.a[std::size_t(a)] + u[std::size_t(a)] - pp.b[std::size_t(a)], 2);
          b2 += std::pow(pp.a[std::size_t(a)] - pp.b[std::size_t(a)], 2);
        }
        e += std::sqrt(d2);
        b += std::sqrt(b2);
      }
      const double n = double(pairs.size());
      ctx.results["landmarks"] = {{"count", pairs.size()}, {"error_mm_mean", e / n}, {"no_motion_mm_mean", b / n}};
      ctx.log.info("register: landmark error of the field " + std::to_string(e / n) + " mm (no motion " + std::to_string(b / n) + " mm), " +
                   std::to_string(pairs.size()) + " points");
    }
  };
  return run_stage(def, argc, argv);
}
