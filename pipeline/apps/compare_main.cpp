// lungmps-compare: the simulated end state against the end-inspiration CT (labels, landmarks,
// measured marker trajectories): report.json, surfaces (.vtp) and plots (.svg/.png).
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "particles/error.hpp"
#include "particles/interpolate.hpp"
#include "particles/voxelize.hpp"
#include "particles/vtu_io.hpp"
#include "pipeline/atomic_file.hpp"
#include "pipeline/csv.hpp"
#include "pipeline/landmark_analysis.hpp"
#include "pipeline/mesh_metrics.hpp"
#include "pipeline/stage.hpp"
#include "pipeline/surfaces.hpp"
#include "pipeline/svg_plot.hpp"
#include "segmentation/image_io.hpp"
#include "segmentation/itk_ops.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"
#include "segmentation/rtstruct.hpp"

using namespace lungmps;
namespace fs = std::filesystem;

namespace {

std::string mm(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// A landmark with its depth below the start surface and the surface's outward normal there (the
// gradient of the start tissue's signed distance, by central differences over half a voxel), when
// that distance is known.
LandmarkSample landmark_sample(const Vec3d& start, const Vec3d& end, const Vec3d& predicted, const Volume<float>* sdf) {
  LandmarkSample ls;
  ls.start = start;
  ls.end = end;
  ls.predicted = predicted;
  if (!sdf) return ls;
  const auto& sp = sdf->grid.spacing;
  const double h = 0.5 * std::min({sp[0], sp[1], sp[2]});
  ls.depth_mm = std::max(0.0, -sample_trilinear(*sdf, start));
  for (std::size_t a = 0; a < 3; ++a) {
    Vec3d hi = start, lo = start;
    hi[a] += h;
    lo[a] -= h;
    ls.normal[a] = sample_trilinear(*sdf, hi) - sample_trilinear(*sdf, lo);
  }
  const double len = std::sqrt(ls.normal[0] * ls.normal[0] + ls.normal[1] * ls.normal[1] + ls.normal[2] * ls.normal[2]);
  if (len > 0)
    for (double& c : ls.normal) c /= len;
  ls.has_surface = true;
  return ls;
}

// The label at a point (nearest voxel; 0 outside the grid).
std::uint8_t label_at(const LabelVolume& v, const Vec3d& p) {
  std::size_t lin;
  return v.grid.nearest_voxel(p, &lin) ? v.data[lin] : 0;
}

// Predicted against true displacement of the landmarks, one colour per axis, and the identity.
std::string displacement_plot_svg(const std::vector<LandmarkSample>& samples) {
  std::vector<Series> ax;
  const char* names[3] = {"x (LR)", "y (AP)", "z (SI)"};
  const char* colours[3] = {"#1f77b4", "#2ca02c", "#d62728"};
  double lo = 0, hi = 0;
  for (std::size_t a = 0; a < 3; ++a) {
    Series sr;
    sr.label = names[a];
    sr.colour = colours[a];
    sr.points = true;
    for (const auto& q : samples) {
      sr.x.push_back(q.end[a] - q.start[a]);
      sr.y.push_back(q.predicted[a] - q.start[a]);
      lo = std::min({lo, sr.x.back(), sr.y.back()});
      hi = std::max({hi, sr.x.back(), sr.y.back()});
    }
    ax.push_back(sr);
  }
  Series id;
  id.label = "predicted = true";
  id.colour = "#555555";
  id.dashed = true;
  id.x = {lo, hi};
  id.y = {lo, hi};
  ax.push_back(id);
  return line_plot_svg("Landmark displacement per axis: predicted against true", "true displacement (mm)", "predicted displacement (mm)", ax);
}

// The analysis's headline figures, for the log.
std::string analysis_line(const nlohmann::json& an, double band_mm) {
  const auto& ev = an["mean_error_vector_mm"];
  std::string line = "landmarks: mean error vector (" + mm(ev[0]) + ", " + mm(ev[1]) + ", " + mm(ev[2]) + ") mm";
  if (an.contains("affine") && !an["affine"].is_null())
    line += "; the best affine fit of the true motion leaves " + mm(an["affine"]["true_motion_residual_mm"]) + " mm";
  if (an.contains("near_surface")) {
    const auto& ns = an["near_surface"];
    line += "; within " + mm(band_mm) + " mm of the start surface (" + std::to_string(std::size_t(ns["n"])) + " points) the true motion is " +
            mm(ns["true_normal_mm"]) + " mm normal and " + mm(ns["true_tangential_mm"]) + " mm tangential, the error " +
            mm(ns["error_normal_mm"]) + " and " + mm(ns["error_tangential_mm"]) + " mm";
  }
  return line;
}

nlohmann::json stats(std::vector<double> v) {
  if (v.empty()) return nullptr;
  double s = 0, s2 = 0;
  for (double x : v) { s += x; s2 += x * x; }
  const double n = double(v.size()), mean = s / n;
  std::sort(v.begin(), v.end());
  auto q = [&](double f) { return v[std::min(v.size() - 1, std::size_t(f * double(v.size() - 1) + 0.5))]; };
  return {{"n", v.size()}, {"mean", mean}, {"sd", std::sqrt(std::max(0.0, s2 / n - mean * mean))}, {"median", q(0.5)},
          {"p95", q(0.95)}, {"max", v.back()}};
}

// Moves the voxels of the start label map by the particle field into the end grid (nearest voxel),
// then closes the small gaps that forward mapping leaves. With `forward`, also the field itself on
// the start grid (mm; zero where undefined) and `defined` (1 where a tissue voxel has particles
// within the field's support).
LabelVolume warp_labels(const LabelVolume& start, const ImageGrid& target, const DisplacementField& u,
                        VectorVolume* forward = nullptr, LabelVolume* defined = nullptr) {
  LabelVolume out(target);
  const auto& g = start.grid;
  VectorVolume fw(g, {0.f, 0.f, 0.f});
  LabelVolume def(g);
  // The field at every tissue voxel (the costly part, slice by slice side by side), then the push.
#pragma omp parallel for schedule(dynamic, 1)
  for (long k = 0; k < long(g.size[2]); ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        const auto l = start.at(i, j, std::size_t(k));
        if (!l || l == 3) continue;
        Vec3d d;
        if (!u.at(g.to_physical(double(i), double(j), double(k)), &d)) continue;
        fw.at(i, j, std::size_t(k)) = {float(d[0]), float(d[1]), float(d[2])};
        def.at(i, j, std::size_t(k)) = 1;
      }
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        if (!def.at(i, j, k)) continue;
        const auto p = g.to_physical(double(i), double(j), double(k));
        const auto& d = fw.at(i, j, k);
        std::size_t q;
        if (target.nearest_voxel({p[0] + d[0], p[1] + d[1], p[2] + d[2]}, &q)) out.data[q] = start.at(i, j, k);
      }
  if (forward) *forward = std::move(fw);
  if (defined) *defined = std::move(def);
  // Per label, a closing of one voxel fills the holes of forward mapping in expanded tissue.
  LabelVolume res(target);
  const double r = std::max({target.spacing[0], target.spacing[1], target.spacing[2]});
  for (int l = 1; l < 256; ++l) {
    bool any = false;
    for (auto x : out.data) if (x == l) { any = true; break; }
    if (!any) continue;
    const auto m = seg::closing(seg::select_label(out, std::uint8_t(l)), r);
    for (std::size_t q = 0; q < m.data.size(); ++q)
      if (m.data[q] && (res.data[q] == 0 || out.data[q] == l)) res.data[q] = std::uint8_t(l);
  }
  return res;
}

// The pull-back field on the end grid (ITK's and plastimatch's convention for warping: output(y) =
// input(y + u(y))): for each voxel y of the deformed labels and within four voxels of them, the
// start point X with X + u(X) = y, found by fixed-point iteration X <- y - u(X) from the start voxel
// the forward field (warp_labels') put nearest (or a neighbour's); u(y) = X - y where the iteration
// lands within a quarter voxel of y (outside the tissue too, where the particles' field reaches: a
// warp then lands on background there). `defined` is 1 where it does.
void pullback_field(const VectorVolume& forward, const LabelVolume& forward_defined, const LabelVolume& deformed,
                    const DisplacementField& u, VectorVolume* back, LabelVolume* defined) {
  const auto& g = forward.grid;
  const auto& t = deformed.grid;
  *back = VectorVolume(t, {0.f, 0.f, 0.f});
  *defined = LabelVolume(t);
  std::vector<Vec3d> seed(t.voxel_count(), Vec3d{0, 0, 0});
  std::vector<std::uint8_t> has(t.voxel_count(), 0);
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i) {
        if (!forward_defined.at(i, j, k)) continue;
        const auto X = g.to_physical(double(i), double(j), double(k));
        const auto& d = forward.at(i, j, k);
        std::size_t q;
        if (t.nearest_voxel({X[0] + d[0], X[1] + d[1], X[2] + d[2]}, &q)) {
          seed[q] = X;
          has[q] = 1;
        }
      }
  // Voxels without a seed (forward mapping leaves holes where tissue expands, and the band around
  // the tissue has none) take a neighbour's, four times over.
  for (int pass = 0; pass < 4; ++pass) {
    auto h2 = has;
    for (std::size_t k = 0; k < t.size[2]; ++k)
      for (std::size_t j = 0; j < t.size[1]; ++j)
        for (std::size_t i = 0; i < t.size[0]; ++i) {
          const auto q = t.linear(i, j, k);
          if (has[q]) continue;
          for (int c = 0; c < 27 && !h2[q]; ++c) {
            const long a = long(i) + c % 3 - 1, b = long(j) + (c / 3) % 3 - 1, e = long(k) + c / 9 - 1;
            if (!t.inside(a, b, e)) continue;
            const auto r = t.linear(std::size_t(a), std::size_t(b), std::size_t(e));
            if (has[r]) {
              seed[q] = seed[r];
              h2[q] = 1;
            }
          }
        }
    has.swap(h2);
  }
  const double tol = 0.25 * std::min({t.spacing[0], t.spacing[1], t.spacing[2]});
#pragma omp parallel for schedule(dynamic, 4)
  for (long k = 0; k < long(t.size[2]); ++k)
    for (std::size_t j = 0; j < t.size[1]; ++j)
      for (std::size_t i = 0; i < t.size[0]; ++i) {
        const auto q = t.linear(i, j, std::size_t(k));
        if (!has[q]) continue;
        const auto y = t.to_physical(double(i), double(j), double(k));
        Vec3d X = seed[q], d{0, 0, 0};
        bool ok = true;
        for (int it = 0; it < 20 && ok; ++it) {
          ok = u.at(X, &d);
          if (!ok) break;
          double step2 = 0;
          for (int a = 0; a < 3; ++a) {
            const double nx = y[std::size_t(a)] - d[std::size_t(a)];
            step2 += (nx - X[std::size_t(a)]) * (nx - X[std::size_t(a)]);
            X[std::size_t(a)] = nx;
          }
          if (step2 < 1e-2 * tol * tol) break;  // converged (a step under a tenth of the tolerance): the residual check below decides
        }
        if (!ok || !u.at(X, &d)) continue;
        double r2 = 0;
        for (int a = 0; a < 3; ++a) r2 += std::pow(X[std::size_t(a)] + d[std::size_t(a)] - y[std::size_t(a)], 2);
        if (r2 > tol * tol) continue;
        back->data[q] = {float(X[0] - y[0]), float(X[1] - y[1]), float(X[2] - y[2])};
        defined->data[q] = 1;
      }
}

// The start labels warped by the pull-back field: out(y) = start(y + u(y)) (nearest voxel) where
// `back_defined` is 1, `pushed` (the forward-mapped labels) elsewhere.
LabelVolume pull_labels_back(const LabelVolume& start, const VectorVolume& back, const LabelVolume& back_defined,
                             const LabelVolume& pushed) {
  LabelVolume out = pushed;
  const auto& t = back.grid;
  for (std::size_t k = 0; k < t.size[2]; ++k)
    for (std::size_t j = 0; j < t.size[1]; ++j)
      for (std::size_t i = 0; i < t.size[0]; ++i) {
        const auto q = t.linear(i, j, k);
        if (!back_defined.data[q]) continue;
        const auto y = t.to_physical(double(i), double(j), double(k));
        const auto& u = back.data[q];
        std::size_t v;
        const std::uint8_t l = start.grid.nearest_voxel({y[0] + u[0], y[1] + u[1], y[2] + u[2]}, &v) ? start.data[v] : 0;
        out.data[q] = l == 3 ? 0 : l;  // the airways are not carried (as in warp_labels)
      }
  return out;
}

// A stage summary (DIR/<stage>.json) and, through the "inputs" it lists, the summaries of the
// stages that wrote them (an input's folder holds a summary whose "outputs" name that file), each
// once, keyed by its folder's name. A summary that cannot be read is left out with a warning.
std::vector<std::pair<std::string, nlohmann::json>> upstream_stage_summaries(const fs::path& first, Logger& log) {
  std::vector<std::pair<std::string, nlohmann::json>> out;
  std::vector<fs::path> todo{first};
  std::set<std::string> seen;
  auto canonical = [](const fs::path& p) {
    std::error_code ec;
    const auto c = fs::weakly_canonical(fs::absolute(p), ec);
    return ec ? fs::absolute(p).lexically_normal().string() : c.string();
  };
  while (!todo.empty()) {
    const fs::path f = todo.back();
    todo.pop_back();
    if (!seen.insert(canonical(f)).second || !fs::exists(f)) continue;
    nlohmann::json sj;
    try {
      std::ifstream in(f);
      sj = nlohmann::json::parse(in);
    } catch (const std::exception& ex) {
      log.warn(f.string() + ": not a readable stage summary, its time is left out (" + ex.what() + ")");
      continue;
    }
    // The phantom makes a run's input data (sample_ct/), it is not a stage of the run.
    if (sj.value("stage", std::string()) == "phantom") continue;
    out.emplace_back(fs::absolute(f).lexically_normal().parent_path().filename().string(), sj);
    if (!sj.contains("inputs") || !sj["inputs"].is_array()) continue;
    for (const auto& in : sj["inputs"]) {
      if (!in.contains("path") || !in["path"].is_string()) continue;
      const fs::path ip = in["path"].get<std::string>();
      const std::string want = canonical(ip);
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(fs::absolute(ip).parent_path(), ec)) {
        if (e.path().extension() != ".json" || e.path().filename().string().find('.') != e.path().filename().string().rfind('.')) continue;
        // A summary of this folder's stage: it lists the input among its outputs.
        try {
          std::ifstream is(e.path());
          const auto cand = nlohmann::json::parse(is);
          if (!cand.contains("outputs") || !cand.contains("stage")) continue;
          for (const auto& o : cand["outputs"]) {
            // (outputs are named relative to the summary's folder)
            const fs::path op = o.is_string() ? o.get<std::string>() : o.value("path", std::string());
            if (!op.empty() && canonical(op.is_absolute() ? op : e.path().parent_path() / op) == want) {
              todo.push_back(e.path());
              break;
            }
          }
        } catch (const std::exception&) {
          continue;  // not a stage summary
        }
      }
    }
  }
  return out;
}

// The start CT on the pull-back field's grid: out(y) = ct(y + u(y)) (trilinear) where `defined`
// is 1, ct(y) elsewhere (the start CT shows through unmoved, as with plastimatch's warp).
CtVolume pull_ct_back(const CtVolume& ct, const VectorVolume& back, const LabelVolume& defined) {
  const auto& t = back.grid;
  CtVolume out(t);
#pragma omp parallel for schedule(static)
  for (long k = 0; k < long(t.size[2]); ++k)
    for (std::size_t j = 0; j < t.size[1]; ++j)
      for (std::size_t i = 0; i < t.size[0]; ++i) {
        const auto q = t.linear(i, j, std::size_t(k));
        auto y = t.to_physical(double(i), double(j), double(k));
        if (defined.data[q])
          for (int a = 0; a < 3; ++a) y[std::size_t(a)] += back.data[q][std::size_t(a)];
        const auto c = trilinear_cell(ct.grid, y);
        double v = 0;
        for (int e = 0; e < 8; ++e) v += c.weight[e] * ct.data[c.voxel[e]];
        out.data[q] = std::int16_t(std::lround(std::clamp(v, -32768.0, 32767.0)));
      }
  return out;
}

// Normalised cross-correlation and mean |difference| (HU) of two CTs on one grid inside the lungs
// (labels 1 and 2) of `region`.
struct CtSimilarity {
  std::size_t n = 0;
  double ncc = 0, mean_abs = 0;
};
CtSimilarity ct_similarity(const CtVolume& a, const CtVolume& b, const LabelVolume& region) {
  CtSimilarity r;
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, sd = 0;
  for (std::size_t q = 0; q < a.data.size(); ++q) {
    const auto l = region.data[q];
    if (l != 1 && l != 2) continue;
    const double x = a.data[q], y = b.data[q];
    sa += x; sb += y; saa += x * x; sbb += y * y; sab += x * y; sd += std::fabs(x - y);
    ++r.n;
  }
  if (!r.n) return r;
  const double n = double(r.n), va = saa / n - sa * sa / n / n, vb = sbb / n - sb * sb / n / n;
  r.ncc = va > 0 && vb > 0 ? (sab / n - sa * sb / n / n) / std::sqrt(va * vb) : 0;
  r.mean_abs = sd / n;
  return r;
}

struct Extent {
  double si = 0, lr_upper = 0, lr_lower = 0, ap_upper = 0, ap_lower = 0;
};
// SI length of a label, and its LR and AP widths in the upper and lower thirds of its SI range.
// `sup`: the particles' superior_z (+1: +z superior; -1: voxelize found the z axis flipped), so that
// "upper" is the anatomy's.
Extent extent(const LabelVolume& v, std::uint8_t l, double sup) {
  const auto& g = v.grid;
  std::vector<Vec3d> pts;
  for (std::size_t k = 0; k < g.size[2]; ++k)
    for (std::size_t j = 0; j < g.size[1]; ++j)
      for (std::size_t i = 0; i < g.size[0]; ++i)
        if (v.at(i, j, k) == l) {
          auto p = g.to_physical(double(i), double(j), double(k));
          p[2] *= sup;
          pts.push_back(p);
        }
  Extent e;
  if (pts.empty()) return e;
  double zlo = 1e300, zhi = -1e300;
  for (const auto& p : pts) { zlo = std::min(zlo, p[2]); zhi = std::max(zhi, p[2]); }
  e.si = zhi - zlo;
  auto width = [&](double z0, double z1, int axis) {
    double lo = 1e300, hi = -1e300;
    for (const auto& p : pts)
      if (p[2] >= z0 && p[2] <= z1) { lo = std::min(lo, p[std::size_t(axis)]); hi = std::max(hi, p[std::size_t(axis)]); }
    return hi > lo ? hi - lo : 0.0;
  };
  const double third = e.si / 3;
  e.lr_upper = width(zhi - third, zhi, 0);
  e.ap_upper = width(zhi - third, zhi, 1);
  e.lr_lower = width(zlo, zlo + third, 0);
  e.ap_lower = width(zlo, zlo + third, 1);
  return e;
}

nlohmann::json extent_json(const Extent& e) {
  return {{"si_mm", e.si}, {"lr_upper_mm", e.lr_upper}, {"lr_lower_mm", e.lr_lower}, {"ap_upper_mm", e.ap_upper}, {"ap_lower_mm", e.ap_lower}};
}

}  // namespace

int main(int argc, char** argv) {
  StageDef def;
  def.name = "compare";
  def.description =
      "Compares a simulated end state with the end-inspiration CT: volumes, Dice, surface distance, SI/RL/AP\n"
      "expansion of each lung (upper and lower part), tumor volume and centroid shift, landmark error with\n"
      "the no-motion baseline, marker RMSE against measured trajectories. Writes DIR/report.json,\n"
      "surfaces (surface_<start|simulated|end>_<label>.vtp) and plots (.svg, .png).";
  def.options = {{"initial", "FILE", "particles.vtu (the reference configuration)", true},
                 {"final", "FILE", "final.vtu of lungmps-simulate", false},
                 {"sim", "DIR", "a lungmps-simulate folder (final.vtu, markers.csv)", false},
                 {"start-labels", "FILE", "label map of the start state (surfaces, warped labels, Dice)", false},
                 {"end-labels", "FILE", "end-inspiration label map", false},
                 {"landmarks", "FILE", "CSV name,x0,y0,z0,x1,y1,z1 (mm; start and end of the same tissue point)", false},
                 {"landmarks-voxels", "", "the landmark CSV holds voxel indices: x0.. into --start-labels, x1.. into --end-labels", false},
                 {"landmarks-dirlab", "START,END", "DIR-Lab landmark files as they come (x y z, 1-based voxel indices, one file per phase), into --start-labels and --end-labels", false},
                 {"trajectories", "FILE", "measured marker displacement: CSV time_s,marker,dx_mm,dy_mm,dz_mm", false},
                 {"start-ct", "FILE|DIR", "the start CT: written deformed onto the end grid (deformed_start_ct.nii.gz, by the pull-back field; needs --start-labels)", false},
                 {"end-ct", "FILE|DIR", "the end CT: the deformed start CT against it inside the end lungs (NCC, mean |HU difference|, before and after)", false}};
  def.run = [&](StageContext& ctx) {
    const std::string ip = ctx.arg("initial");
    std::string fp = ctx.arg_or("final", "");
    const std::string simdir = ctx.arg_or("sim", "");
    if (fp.empty() && simdir.empty()) throw UsageError("give --final FILE or --sim DIR");
    if (fp.empty()) fp = (fs::path(simdir) / "final.vtu").string();
    ctx.add_input("initial", ip);
    ctx.add_input("final", fp);
    const auto ps = read_particles_vtu(ip);
    const auto fin = read_points_vtu(fp);
    if (fin.x.size() != ps.size() || !fin.arrays.count("displacement_mm"))
      throw InputError(fp + ": does not match " + ip + " (" + std::to_string(fin.x.size()) + " points for " +
                       std::to_string(ps.size()) + " particles, or no displacement_mm)");
    const DisplacementField field(ps, fin.arrays.at("displacement_mm"));
    nlohmann::json rep = nlohmann::json::object();
    std::vector<std::string> plots;

    LabelVolume start, end, sim;
    const bool has_start = ctx.has("start-labels"), has_end = ctx.has("end-labels");
    if (ctx.has("start-ct") && !has_start) throw UsageError("--start-ct needs --start-labels (the pull-back field is built from them)");
    if (ctx.has("end-ct") && !(ctx.has("start-ct") && has_end))
      throw UsageError("--end-ct needs --start-ct and --end-labels (the deformed start CT, compared inside the end lungs)");
    if (has_start) { ctx.add_input("start_labels", ctx.arg("start-labels")); start = seg::read_labels(ctx.arg("start-labels")); }
    if (has_end) { ctx.add_input("end_labels", ctx.arg("end-labels")); end = seg::read_labels(ctx.arg("end-labels")); }
    if (has_start) {
      // What a user takes to other tools: the deformed start labels on the end grid (NIfTI, and a
      // MetaImage copy that ParaView opens in place), and the forward field on the start grid: the
      // tissue at start voxel x goes to x + u(x) (mm, LPS), defined where displacement_forward_mask is 1.
      VectorVolume forward;
      LabelVolume defined;
      ctx.log.progress(0.0, "compare: warping the start labels");
      const LabelVolume pushed = warp_labels(start, has_end ? end.grid : start.grid, field, &forward, &defined);
      write_atomic(ctx.output("displacement_forward_mm.mha"), [&](const std::string& t) { seg::write_vector(t, forward); });
      write_atomic(ctx.output("displacement_forward_mask.nii.gz"), [&](const std::string& t) { seg::write_labels(t, defined); });
      ctx.add_output("displacement_forward_mm.mha");
      ctx.add_output("displacement_forward_mask.nii.gz");
      // And the pull-back field on the end grid, for plastimatch warp --xf and ITK's resampling.
      ctx.log.progress(0.2, "compare: the pull-back field");
      VectorVolume back;
      LabelVolume back_defined;
      pullback_field(forward, defined, pushed, field, &back, &back_defined);
      // The deformed labels are pulled back (each end voxel takes the start label where its field
      // lands: no holes, the volume the moved surface encloses), and pushed forward where the
      // pull-back is not defined.
      sim = pull_labels_back(start, back, back_defined, pushed);
      if (ctx.has("start-ct")) {
        ctx.log.progress(0.4, "compare: the deformed start CT");
        ctx.add_input("start_ct", ctx.arg("start-ct"));
        seg::CtReadInfo info;
        const CtVolume ct0 = seg::read_ct(ctx.arg("start-ct"), "", &info);
        if (info.kind == "dicom") {
          // The start CT is a DICOM series: the lungs and tumor at the start and at the simulated
          // end state as RT Structure Sets that reference it (its slices, Frame of Reference and
          // study), for a planning system; contours on the series' own slices (the deformed labels
          // taken onto the start grid), ROIs named as TG-263 does.
          ctx.log.progress(0.3, "compare: RTSTRUCTs of the start and simulated state");
          const auto ref = seg::read_series_ref(ctx.arg("start-ct"), info.series_uid);
          const LabelVolume sim_on_start = seg::resample_nearest(sim, start.grid);
          auto rois_of = [&](const LabelVolume& v) {
            std::vector<seg::RtRoi> rois;
            const std::pair<std::uint8_t, const char*> names[] = {{1, "Lung_R"}, {2, "Lung_L"}, {4, "GTV"}};
            for (const auto& [l, name] : names) {
              seg::RtRoi r;
              r.number = int(l);
              r.name = name;
              r.contours = seg::label_contours(v, l);
              if (!r.contours.empty()) rois.push_back(std::move(r));
            }
            return rois;
          };
          if (!(start.grid.size == ct0.grid.size))
            throw InputError(ctx.arg("start-labels") + ": not on the grid of the start CT " + ctx.arg("start-ct") + " (the RTSTRUCT's slices)");
          const std::pair<const char*, const LabelVolume*> sets[] = {{"rtstruct_start.dcm", &start}, {"rtstruct_simulated.dcm", &sim_on_start}};
          for (const auto& [file, v] : sets) {
            const bool is_start = std::string(file) == "rtstruct_start.dcm";
            const auto rois = rois_of(*v);
            write_atomic(ctx.output(file), [&](const std::string& t) {
              seg::write_rtstruct(t, rois, ref, is_start ? "lungmps start" : "lungmps sim",
                                  is_start ? "lungmps: lungs and tumor at the start (segmented)"
                                           : "lungmps: lungs and tumor at the simulated end state");
            });
            ctx.add_output(file);
          }
          ctx.log.info("RTSTRUCTs referencing series " + ref.series_uid + " (" + std::to_string(ref.slices.size()) +
                       " slices): rtstruct_start.dcm, rtstruct_simulated.dcm");
        }
        const CtVolume warped = pull_ct_back(ct0, back, back_defined);
        write_atomic(ctx.output("deformed_start_ct.nii.gz"), [&](const std::string& t) { seg::write_ct(t, warped); });
        ctx.add_output("deformed_start_ct.nii.gz");
        if (ctx.has("end-ct")) {
          ctx.add_input("end_ct", ctx.arg("end-ct"));
          const CtVolume ct1 = seg::read_ct(ctx.arg("end-ct"));
          if (!(ct1.grid.size == warped.grid.size))
            throw InputError(ctx.arg("end-ct") + ": its grid (" + std::to_string(ct1.grid.size[0]) + " x " + std::to_string(ct1.grid.size[1]) +
                             " x " + std::to_string(ct1.grid.size[2]) + ") is not the end labels' grid");
          // Before: the start CT where it lies on the end grid (no motion); after: deformed.
          const CtVolume unmoved = pull_ct_back(ct0, VectorVolume(ct1.grid, {0.f, 0.f, 0.f}), LabelVolume(ct1.grid));
          const auto before = ct_similarity(unmoved, ct1, end), after = ct_similarity(warped, ct1, end);
          rep["ct_similarity"] = {{"region", "the end labels' lungs (1, 2)"}, {"voxels", after.n},
                                  {"ncc_before", before.ncc}, {"ncc_after", after.ncc},
                                  {"mean_abs_hu_difference_before", before.mean_abs}, {"mean_abs_hu_difference_after", after.mean_abs}};
          ctx.log.info("the start CT against the end CT inside the end lungs: NCC " + mm(before.ncc) + " -> " + mm(after.ncc) +
                       " deformed, mean |HU difference| " + mm(before.mean_abs) + " -> " + mm(after.mean_abs));
        }
      }
      for (const char* f : {"deformed_start_labels.nii.gz", "deformed_start_labels.mha"}) {
        write_atomic(ctx.output(f), [&](const std::string& t) { seg::write_labels(t, sim); });
        ctx.add_output(f);
      }
      write_atomic(ctx.output("displacement_pullback_mm.mha"), [&](const std::string& t) { seg::write_vector(t, back); });
      write_atomic(ctx.output("displacement_pullback_mask.nii.gz"), [&](const std::string& t) { seg::write_labels(t, back_defined); });
      ctx.add_output("displacement_pullback_mm.mha");
      ctx.add_output("displacement_pullback_mask.nii.gz");
    }

    // Volumes, overlap, expansion, per label.
    if (has_start) {
      nlohmann::json per = nlohmann::json::object();
      const LabelVolume start_on_end = has_end ? seg::resample_nearest(start, end.grid) : LabelVolume();
      for (int l : {1, 2, 4}) {
        const auto s0 = seg::label_stats(start, std::uint8_t(l));
        if (!s0.voxels) continue;
        const auto s1 = seg::label_stats(sim, std::uint8_t(l));
        nlohmann::json j = {{"volume_start_ml", s0.volume_ml}, {"volume_simulated_ml", s1.volume_ml},
                            {"extent_start", extent_json(extent(start, std::uint8_t(l), ps.superior_z))},
                            {"extent_simulated", extent_json(extent(sim, std::uint8_t(l), ps.superior_z))},
                            {"centroid_start_mm", s0.centroid_mm}, {"centroid_simulated_mm", s1.centroid_mm}};
        if (has_end) {
          const auto s2 = seg::label_stats(end, std::uint8_t(l));
          j["volume_end_ml"] = s2.volume_ml;
          j["centroid_end_mm"] = s2.centroid_mm;
          j["extent_end"] = extent_json(extent(end, std::uint8_t(l), ps.superior_z));
          // The rigid part of the motion: the simulated centroid against the end labels'. A drive
          // whose pulls do not balance slides the whole body (Learn2Reg at 6 mm once slid 15 mm).
          if (s2.voxels && s1.voxels) {
            const double ec = std::sqrt(std::pow(s1.centroid_mm[0] - s2.centroid_mm[0], 2) + std::pow(s1.centroid_mm[1] - s2.centroid_mm[1], 2) +
                                        std::pow(s1.centroid_mm[2] - s2.centroid_mm[2], 2));
            const double shift = std::sqrt(std::pow(s2.centroid_mm[0] - s0.centroid_mm[0], 2) + std::pow(s2.centroid_mm[1] - s0.centroid_mm[1], 2) +
                                           std::pow(s2.centroid_mm[2] - s0.centroid_mm[2], 2));
            j["centroid_error_mm"] = ec;
            if (l != 4 && ec > 2.0 + 0.2 * shift)
              ctx.log.warn(std::string(seg::label_name(std::uint8_t(l))) + ": the simulated centroid lies " + mm(ec) + " mm from the end labels' (which moved " +
                           mm(shift) + " mm): the body as a whole did not follow its targets (an unbalanced drive, tissue left behind or cut)");
          }
          if (s2.voxels) {
            j["dice_simulated_vs_end"] = seg::dice(sim, std::uint8_t(l), end, std::uint8_t(l));
            j["dice_start_vs_end"] = seg::dice(start_on_end, std::uint8_t(l), end, std::uint8_t(l));
          }
        }
        per[seg::label_name(std::uint8_t(l))] = j;
      }
      rep["labels"] = per;
      if (per.contains("tumor")) {
        auto& t = per["tumor"];
        const Vec3d c0 = t["centroid_start_mm"], c1 = t["centroid_simulated_mm"];
        nlohmann::json tj = {{"volume_change_simulated", t["volume_simulated_ml"].get<double>() / t["volume_start_ml"].get<double>() - 1},
                             {"centroid_shift_simulated_mm", {c1[0] - c0[0], c1[1] - c0[1], c1[2] - c0[2]}}};
        if (t.contains("centroid_end_mm")) {
          const Vec3d c2 = t["centroid_end_mm"];
          const Vec3d err{c1[0] - c2[0], c1[1] - c2[1], c1[2] - c2[2]};
          tj["centroid_shift_end_mm"] = {c2[0] - c0[0], c2[1] - c0[1], c2[2] - c0[2]};
          tj["centroid_error_mm"] = err;
          tj["centroid_error_norm_mm"] = std::sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]);
          tj["volume_change_end"] = t["volume_end_ml"].get<double>() / t["volume_start_ml"].get<double>() - 1;
        }
        rep["tumor"] = tj;
      }
      // Surfaces: start, the same mesh moved, and the end CT; SI/AP/LR displacement and the signed
      // distance to the end surface on each point. The surface distance is measured between the
      // meshes (moved start against end, both ways), not between label maps.
      ctx.log.progress(0.5, "compare: surfaces");
      std::vector<double> px, pz, pu;
      for (int l : {1, 2, 4}) {
        auto s = label_surface(start, std::uint8_t(l));
        if (s.x.empty()) continue;
        const std::string name = seg::label_name(std::uint8_t(l));
        Surface moved = s;
        const std::size_t nv = s.x.size();
        std::vector<double> lr(nv), ap(nv), si(nv), dist(nv, 0), supported(nv, 1);
        // A vertex with no particle within the field's support (the mesh is smoothed over the
        // label map's staircase; tissue voxelize left out) takes the field extended from the
        // nearest particles, and is counted.
        std::size_t unsupported = 0, lost = 0;
        double farthest = 0;
        for (std::size_t q = 0; q < nv; ++q) {
          Vec3d d{0, 0, 0};
          if (!field.at({s.x[q], s.y[q], s.z[q]}, &d)) {
            double near = 0;
            supported[q] = 0;
            ++unsupported;
            if (field.extrapolate({s.x[q], s.y[q], s.z[q]}, 50.0, &d, &near)) farthest = std::max(farthest, near);
            else { d = {0, 0, 0}; ++lost; }
          }
          moved.x[q] += d[0];
          moved.y[q] += d[1];
          moved.z[q] += d[2];
          lr[q] = d[0];
          ap[q] = d[1];
          si[q] = d[2];
          if (l != 4) { px.push_back(s.x[q]); pz.push_back(s.z[q]); pu.push_back(d[2]); }
        }
        if (unsupported)
          ctx.log.warn(name + ": " + std::to_string(unsupported) + " of " + std::to_string(nv) +
                       " surface vertices have no particle within " + mm(field.radius_mm()) +
                       " mm; their motion is extended from particles up to " + mm(farthest) + " mm away" +
                       (lost ? " (" + std::to_string(lost) + " farther than 50 mm keep zero)" : std::string()) +
                       " (point array supported = 0 in surface_simulated_" + name + ".vtp)");
        nlohmann::json sj = {{"volume_start_mesh_ml", mesh_volume_ml(s)}, {"volume_simulated_mesh_ml", mesh_volume_ml(moved)},
                             {"unsupported_vertices", {{"count", unsupported}, {"of", nv}, {"beyond_50_mm", lost},
                                                       {"max_distance_to_particle_mm", farthest}}}};
        moved.arrays = {{"lr_displacement_mm", lr}, {"ap_displacement_mm", ap}, {"si_displacement_mm", si}, {"supported", supported}};
        Surface e;
        if (has_end) e = label_surface(end, std::uint8_t(l));
        if (!e.x.empty()) {
          // Signed: negative where the moved vertex lies inside the end label.
          dist = distance_to_mesh(moved, e);
          for (std::size_t q = 0; q < nv; ++q)
            if (label_at(end, {moved.x[q], moved.y[q], moved.z[q]}) == l) dist[q] = -dist[q];
          moved.arrays.push_back({"distance_to_end_surface_mm", dist});
          std::vector<double> both = distance_to_mesh(e, moved);
          for (double v : dist) both.push_back(std::fabs(v));
          sj["surface_distance_mm"] = stats(both);
          sj["volume_end_mesh_ml"] = mesh_volume_ml(e);
          write_atomic(ctx.output("surface_end_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, e); });
          ctx.add_output("surface_end_" + name + ".vtp");
        }
        write_atomic(ctx.output("surface_start_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, s); });
        write_atomic(ctx.output("surface_simulated_" + name + ".vtp"), [&](const std::string& t) { write_surface_vtp(t, moved); });
        ctx.add_output("surface_start_" + name + ".vtp");
        ctx.add_output("surface_simulated_" + name + ".vtp");
        if (rep["labels"].contains(name)) rep["labels"][name].update(sj);
      }
      if (!px.empty())
        for (auto& f : write_plot(ctx.out.string(), "si_displacement_surface",
                                  scatter_colour_svg("SI displacement over the lung surface (coronal view, start positions)",
                                                     "x (mm, patient left +)", "z (mm, superior +)", px, pz, pu, "u_SI (mm)")))
          plots.push_back(f);
    }

    // Landmarks.
    if (ctx.has("landmarks") && ctx.has("landmarks-dirlab")) throw UsageError("--landmarks and --landmarks-dirlab exclude each other");
    if (ctx.has("landmarks") || ctx.has("landmarks-dirlab")) {
      std::vector<PointPair> pairs;
      if (ctx.has("landmarks-dirlab")) {
        const std::string& v = ctx.arg("landmarks-dirlab");
        const auto comma = v.find(',');
        if (comma == std::string::npos || v.find(',', comma + 1) != std::string::npos)
          throw UsageError("--landmarks-dirlab " + v + ": give two files, START,END");
        ctx.add_input("landmarks_start", v.substr(0, comma));
        ctx.add_input("landmarks_end", v.substr(comma + 1));
        pairs = read_dirlab_pairs(v.substr(0, comma), v.substr(comma + 1));
      } else {
        ctx.add_input("landmarks", ctx.arg("landmarks"));
        pairs = read_point_pairs_csv(ctx.arg("landmarks"));
      }
      // Voxel indices (--landmarks-voxels, or DIR-Lab's files, 0-based once read) through each
      // label map's own index-to-physical transform.
      if (ctx.has("landmarks-voxels") || ctx.has("landmarks-dirlab")) {
        if (!has_start || !has_end)
          throw UsageError(std::string(ctx.has("landmarks-dirlab") ? "--landmarks-dirlab" : "--landmarks-voxels") +
                           " needs --start-labels and --end-labels (their index-to-physical transforms)");
        for (auto& p : pairs) {
          p.a = start.grid.to_physical(p.a[0], p.a[1], p.a[2]);
          p.b = end.grid.to_physical(p.b[0], p.b[1], p.b[2]);
        }
      }
      std::vector<double> err, base;
      std::vector<LandmarkSample> samples;
      // Depth below the start surface and its normal, from the signed distance of the start labels'
      // tissue (voxelize's default kept labels: all but the airways): where each point lies against
      // what the drive is given.
      Volume<float> tissue_sdf;
      if (has_start) {
        LabelVolume tissue(start.grid);
        for (std::size_t v = 0; v < start.data.size(); ++v) tissue.data[v] = kept_label(start.data[v], {});
        tissue_sdf = seg::surface_signed_distance_mm(tissue);
      }
      std::size_t outside = 0, outside_tissue = 0;
      std::string rows = "name,x0_mm,y0_mm,z0_mm,x1_mm,y1_mm,z1_mm,predicted_x_mm,predicted_y_mm,predicted_z_mm,error_mm,no_motion_mm\n";
      for (const auto& p : pairs) {
        Vec3d d;
        // A point outside the start labels' tissue is still scored (by the particles' field).
        if (has_start && sample_trilinear(tissue_sdf, p.a) > 0) ++outside_tissue;
        if (!field.at(p.a, &d)) { ++outside; continue; }
        const Vec3d q{p.a[0] + d[0], p.a[1] + d[1], p.a[2] + d[2]};
        const double e = std::sqrt(std::pow(q[0] - p.b[0], 2) + std::pow(q[1] - p.b[1], 2) + std::pow(q[2] - p.b[2], 2));
        const double b = std::sqrt(std::pow(p.a[0] - p.b[0], 2) + std::pow(p.a[1] - p.b[1], 2) + std::pow(p.a[2] - p.b[2], 2));
        err.push_back(e);
        base.push_back(b);
        samples.push_back(landmark_sample(p.a, p.b, q, has_start ? &tissue_sdf : nullptr));
        char row[512];
        std::snprintf(row, sizeof row, "%s,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.4f,%.4f\n", p.name.c_str(), p.a[0], p.a[1], p.a[2],
                      p.b[0], p.b[1], p.b[2], q[0], q[1], q[2], e, b);
        rows += row;
      }
      if (err.empty()) throw InputError(ctx.arg_or("landmarks", ctx.arg_or("landmarks-dirlab", "")) + ": no landmark lies inside the particle set");
      write_text_atomic(ctx.output("landmark_errors.csv"), rows);
      ctx.add_output("landmark_errors.csv");
      rep["landmarks"] = {{"error_mm", stats(err)}, {"no_motion_mm", stats(base)}, {"outside_particles", outside}};
      if (has_start) rep["landmarks"]["outside_start_tissue"] = outside_tissue;
      const double band = has_start ? 2 * std::max({start.grid.spacing[0], start.grid.spacing[1], start.grid.spacing[2]}) : 0;
      rep["landmarks"]["analysis"] = analyse_landmarks(samples, band, 5.0);
      if (has_start) {
        // Per label of the start labels at each point, when the points lie in more than one.
        std::map<std::uint8_t, std::vector<LandmarkSample>> by;
        for (const auto& q : samples) by[label_at(start, q.start)].push_back(q);
        by.erase(0);
        if (by.size() > 1) {
          nlohmann::json per = nlohmann::json::object();
          for (const auto& [l, v] : by)
            if (v.size() >= 12) per[seg::label_name(l)] = analyse_landmarks(v, band, 5.0);
          rep["landmarks"]["analysis_by_label"] = per;
        }
      }
      for (auto& f : write_plot(ctx.out.string(), "landmark_displacement", displacement_plot_svg(samples))) plots.push_back(f);
      ctx.log.info(analysis_line(rep["landmarks"]["analysis"], band));
      const double m = rep["landmarks"]["error_mm"]["mean"], b = rep["landmarks"]["no_motion_mm"]["mean"];
      for (auto& f : write_plot(ctx.out.string(), "landmark_errors",
                                histogram_svg("Landmark error (" + std::to_string(err.size()) + " points)", "error (mm)", err, 30,
                                              {{"mean", m}, {"no-motion mean", b}})))
        plots.push_back(f);
      ctx.log.info("landmarks: mean error " + std::to_string(m) + " mm (no motion " + std::to_string(b) + " mm), " +
                   std::to_string(outside) + " outside the particles" +
                   (has_start ? ", " + std::to_string(outside_tissue) + " outside the start labels' tissue" : std::string()));
    }

    // The tumor's trajectory (simulate's tumor_trajectory.csv, without markers): its centroid shift
    // per axis over time, the seeds' Figs. 6 and 8 with the tumor as the marker, and the end CT's
    // tumor centroid shift at the end time where the end labels have a tumor.
    if (!simdir.empty() && fs::exists(fs::path(simdir) / "tumor_trajectory.csv")) {
      const std::string tp = (fs::path(simdir) / "tumor_trajectory.csv").string();
      std::ifstream f(tp);
      std::string line;
      std::getline(f, line);
      const char* axes[] = {"LR (x)", "AP (y)", "SI (z)"};
      const char* cols[] = {"#1f77b4", "#2ca02c", "#d62728"};
      std::vector<Series> series;
      for (int a = 0; a < 3; ++a) series.push_back({std::string("tumor ") + axes[a], {}, {}, cols[a], false, false, {}});
      double tmax = 0;
      while (std::getline(f, line)) {
        if (line.find(",tumor,") == std::string::npos) continue;
        const auto v = split_csv_line(line);
        if (v.size() < 12) throw InputError(tp + ": a row has " + std::to_string(v.size()) + " fields, 12 expected");
        const double t = std::stod(v[0]);
        tmax = std::max(tmax, t);
        for (int a = 0; a < 3; ++a) {
          series[std::size_t(a)].x.push_back(t);
          series[std::size_t(a)].y.push_back(std::stod(v[6 + std::size_t(a)]));
        }
      }
      if (!series[0].x.empty()) {
        if (rep.contains("tumor") && rep["tumor"].contains("centroid_shift_end_mm"))
          for (int a = 0; a < 3; ++a)
            series.push_back({std::string("end CT ") + axes[a], {tmax}, {rep["tumor"]["centroid_shift_end_mm"][std::size_t(a)].get<double>()},
                              cols[a], true, true, {}});
        for (auto& pf : write_plot(ctx.out.string(), "tumor_trajectory",
                                   line_plot_svg("Tumor centroid displacement over time (tumor_trajectory.csv)", "time (s)",
                                                 "centroid displacement (mm)", series)))
          plots.push_back(pf);
      }
    }
    // Markers against measured trajectories.
    if (ctx.has("trajectories")) {
      if (simdir.empty()) throw UsageError("--trajectories needs --sim DIR (its markers.csv)");
      ctx.add_input("trajectories", ctx.arg("trajectories"));
      const MarkerSeries meas = read_marker_series_csv(ctx.arg("trajectories"), 2);
      const std::string simcsv = (fs::path(simdir) / "markers.csv").string();
      const MarkerSeries simm = read_marker_series_csv(simcsv, 5, /*allow_empty=*/true);
      if (simm.empty())
        throw InputError(ctx.arg("trajectories") + ": the simulation has no markers (" + simcsv +
                         " is empty); give the markers to lungmps-voxelize --markers");
      nlohmann::json mj = nlohmann::json::object();
      std::vector<Series> series;
      const char* cols[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"};
      int ci = 0;
      for (const auto& [name, mv] : meas) {
        auto it = simm.find(name);
        if (it == simm.end()) throw InputError(ctx.arg("trajectories") + ": marker " + name + " is not in the simulation's markers.csv");
        const auto& sv = it->second;
        double se = 0, emax = 0;
        Series sm{name + " simulated SI", {}, {}, cols[ci % 4], false, false, {}}, ms{name + " measured SI", {}, {}, cols[ci % 4], true, true, {}};
        for (const auto& r : mv) {
          // Linear interpolation of the simulated trajectory at the measured time.
          auto hi = std::lower_bound(sv.begin(), sv.end(), r[0], [](const auto& a, double t) { return a[0] < t; });
          std::array<double, 4> s = hi == sv.end() ? sv.back() : *hi;
          if (hi != sv.begin() && hi != sv.end()) {
            const auto& lo = *(hi - 1);
            const double w = (r[0] - lo[0]) / std::max(1e-12, (*hi)[0] - lo[0]);
            for (int c = 1; c < 4; ++c) s[std::size_t(c)] = lo[std::size_t(c)] + w * ((*hi)[std::size_t(c)] - lo[std::size_t(c)]);
          }
          const double e = std::sqrt(std::pow(s[1] - r[1], 2) + std::pow(s[2] - r[2], 2) + std::pow(s[3] - r[3], 2));
          se += e * e;
          emax = std::max(emax, e);
          ms.x.push_back(r[0]);
          ms.y.push_back(r[3]);
        }
        for (const auto& r : sv) { sm.x.push_back(r[0]); sm.y.push_back(r[3]); }
        series.push_back(sm);
        series.push_back(ms);
        ++ci;
        mj[name] = {{"rmse_mm", std::sqrt(se / double(mv.size()))}, {"max_error_mm", emax}, {"samples", mv.size()}};
      }
      rep["markers"] = mj;
      for (auto& f : write_plot(ctx.out.string(), "marker_trajectories",
                                line_plot_svg("Marker SI displacement: simulated and measured", "time (s)", "SI displacement (mm)", series)))
        plots.push_back(f);
    }
    // The wall time and peak memory of each stage of this run: the simulation's summary, and the
    // summaries of the stages that wrote its inputs, followed back through their inputs (never a
    // sibling folder of another run).
    if (!simdir.empty()) {
      nlohmann::json w = nlohmann::json::object(), mem = nlohmann::json::object();
      for (const auto& [name, sj] : upstream_stage_summaries(fs::path(simdir) / "simulate.json", ctx.log)) {
        w[name] = sj.value("wall_time_s", 0.0);
        if (sj.contains("peak_resident_mb")) mem[name] = sj["peak_resident_mb"];
      }
      rep["stage_wall_time_s"] = w;
      rep["stage_peak_resident_mb"] = mem;
    }
    for (const auto& p : plots) ctx.add_output(p);
    write_json_atomic(ctx.output("report.json"), rep);
    ctx.add_output("report.json");
    ctx.results = rep;
  };
  return run_stage(def, argc, argv);
}
