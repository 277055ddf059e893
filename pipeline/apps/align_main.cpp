// lungmps-align: start and end label maps -> DIR/alignment.json, each label's global map from
// start to end (translation, then rigid, then affine, fitted to the pleural surfaces), for
// lungmps-simulate --alignment (the physics then carries only the residual) and for other tools.
#include <cmath>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "pipeline/simulate/alignment.hpp"
#include "pipeline/stage/atomic_file.hpp"
#include "pipeline/stage/csv.hpp"
#include "pipeline/stage/stage.hpp"
#include "segmentation/align.hpp"
#include "segmentation/image_io.hpp"

using namespace lungmps;

int main(int argc, char** argv) {
  seg::AlignParams p;
  StageDef def;
  def.name = "align";
  def.summary = "each lung's global map from the start to the end label map: translation, rigid, affine";
  def.description =
      "Global alignment of each label of the start map to the same label of the end map (the lungs 1, 2 and\n"
      "the tumor 4 by default): a translation from the centroids, then a rigid map, then an affine map (the\n"
      "tumor's last stage rigid), each fitted by Levenberg-Marquardt with robust weights to the two pleural\n"
      "surfaces' signed distance maps, both ways. A face the scan cut (tissue at the image's edge) is not a\n"
      "surface and takes no part. Writes DIR/alignment.json (per label the map y = A (x - c) + c + t in mm,\n"
      "LPS, and its parts: translation, rotation, principal stretches, volume ratio; each stage's surface\n"
      "mismatch and Dice), which lungmps-simulate --alignment reads, and DIR/align.json, the summary; with\n"
      "--landmarks the map's own landmark error.";
  def.options = {
      {"start-labels", "FILE", "start label map (lungmps-segment, or a mask: every non-zero label is aligned as it is)", true},
      {"end-labels", "FILE", "end label map", true},
      StageOption::integers("labels", "L,..", "the labels to align (default: each of 1, 2 and 4 that both maps hold)", 1, 255),
      {"landmarks", "FILE", "CSV name,x0,y0,z0,x1,y1,z1 (mm): report the alignment's own error at these points", false},
      StageOption::flag("landmarks-voxels", "the landmark CSV holds voxel indices: x0.. into --start-labels, x1.. into --end-labels")};
  def.read_params = [&](ConfigReader& r) { p = seg::read_align_params(r); };
  def.run = [&](StageContext& ctx) {
    ctx.add_input("start_labels", ctx.arg("start-labels"));
    ctx.add_input("end_labels", ctx.arg("end-labels"));
    const auto start = seg::read_labels(ctx.arg("start-labels"));
    const auto end = seg::read_labels(ctx.arg("end-labels"));
    std::vector<std::uint8_t> labels;
    if (ctx.has("labels")) {
      for (long l : ctx.integers("labels")) labels.push_back(std::uint8_t(l));
    } else {
      labels = {label::right_lung, label::left_lung, label::tumor};
    }
    auto info = [&](const std::string& m) { ctx.log.info(m); };
    const auto al = seg::align_labels(start, end, labels, p, info);
    std::vector<PointPair> pairs;
    if (ctx.has("landmarks")) {
      ctx.add_input("landmarks", ctx.arg("landmarks"));
      pairs = read_point_pairs_csv(ctx.arg("landmarks"));
      if (ctx.has("landmarks-voxels"))
        for (auto& pp : pairs) {
          pp.a = start.grid.to_physical(pp.a[0], pp.a[1], pp.a[2]);
          pp.b = end.grid.to_physical(pp.b[0], pp.b[1], pp.b[2]);
        }
    } else if (ctx.has("landmarks-voxels")) {
      throw UsageError("--landmarks-voxels needs --landmarks");
    }
    const auto doc = alignment_json(al, ctx.arg("start-labels"), ctx.arg("end-labels"));
    write_json_atomic(ctx.output("alignment.json"), doc);
    ctx.add_output("alignment.json");
    ctx.results = alignment_results(al, start, pairs, info);
  };
  return run_stage(def, argc, argv);
}
