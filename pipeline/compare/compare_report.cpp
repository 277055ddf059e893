// What lungmps-compare reports, as library code (pipeline/compare_report.hpp).
#include "pipeline/compare/compare_report.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/voxelize.hpp"
#include "pipeline/compare/compare_ops.hpp"
#include "pipeline/compare/mesh_metrics.hpp"
#include "pipeline/report/svg_plot.hpp"
#include "segmentation/metrics.hpp"
#include "segmentation/morphology.hpp"

namespace lungmps {

std::string mm(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// The label at a point (nearest voxel; 0 outside the grid).
std::uint8_t label_at(const LabelVolume& v, const Vec3d& p) {
  std::size_t lin;
  return v.grid.nearest_voxel(p, &lin) ? v.data[lin] : 0;
}

nlohmann::json stats(std::vector<double> v) {
  if (v.empty()) return nullptr;
  double s = 0, s2 = 0;
  for (double x : v) {
    s += x;
    s2 += x * x;
  }
  const double n = double(v.size()), mean = s / n;
  std::sort(v.begin(), v.end());
  auto q = [&](double f) { return v[std::min(v.size() - 1, std::size_t(f * double(v.size() - 1) + 0.5))]; };
  return {{"n", v.size()},    {"mean", mean},   {"sd", std::sqrt(std::max(0.0, s2 / n - mean * mean))},
          {"median", q(0.5)}, {"p95", q(0.95)}, {"max", v.back()}};
}

namespace {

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
  return line_plot_svg("Landmark displacement per axis: predicted against true", "true displacement (mm)", "predicted displacement (mm)",
                       ax);
}

// The analysis's headline figures, for the log.
std::string analysis_line(const nlohmann::json& an, double band_mm) {
  const auto& ev = an["mean_error_vector_mm"];
  std::string line = "landmarks: mean error vector (" + mm(ev[0]) + ", " + mm(ev[1]) + ", " + mm(ev[2]) + ") mm";
  if (an.contains("affine") && !an["affine"].is_null())
    line += "; the best affine fit of the true motion leaves " + mm(an["affine"]["true_motion_residual_mm"]) + " mm";
  if (an.contains("near_surface")) {
    const auto& ns = an["near_surface"];
    line += "; within " + mm(band_mm) + " mm of the start surface (" + std::to_string(std::size_t(ns["n"])) +
            " points) the true motion is " + mm(ns["true_normal_mm"]) + " mm normal and " + mm(ns["true_tangential_mm"]) +
            " mm tangential, the error " + mm(ns["error_normal_mm"]) + " and " + mm(ns["error_tangential_mm"]) + " mm";
  }
  return line;
}

}  // namespace

void report_labels(nlohmann::json& rep, const LabelVolume& start, const LabelVolume& sim, const LabelVolume* end, double superior_z,
                   const ReportSink& sink) {
  nlohmann::json per = nlohmann::json::object();
  const LabelVolume start_on_end = end ? seg::resample_nearest(start, end->grid) : LabelVolume();
  for (std::uint8_t l : {label::right_lung, label::left_lung, label::tumor}) {
    const auto s0 = seg::label_stats(start, l);
    if (!s0.voxels) continue;
    const auto s1 = seg::label_stats(sim, std::uint8_t(l));
    nlohmann::json j = {{"volume_start_ml", s0.volume_ml},
                        {"volume_simulated_ml", s1.volume_ml},
                        {"extent_start", extent_json(extent(start, std::uint8_t(l), superior_z))},
                        {"extent_simulated", extent_json(extent(sim, std::uint8_t(l), superior_z))},
                        {"centroid_start_mm", s0.centroid_mm},
                        {"centroid_simulated_mm", s1.centroid_mm}};
    if (end) {
      const auto s2 = seg::label_stats(*end, std::uint8_t(l));
      j["volume_end_ml"] = s2.volume_ml;
      j["centroid_end_mm"] = s2.centroid_mm;
      j["extent_end"] = extent_json(extent(*end, std::uint8_t(l), superior_z));
      // The rigid part of the motion: the simulated centroid against the end labels'. A drive
      // whose pulls do not balance slides the whole body (Learn2Reg at 6 mm once slid 15 mm).
      if (s2.voxels && s1.voxels) {
        const double ec =
            std::sqrt(std::pow(s1.centroid_mm[0] - s2.centroid_mm[0], 2) + std::pow(s1.centroid_mm[1] - s2.centroid_mm[1], 2) +
                      std::pow(s1.centroid_mm[2] - s2.centroid_mm[2], 2));
        const double shift =
            std::sqrt(std::pow(s2.centroid_mm[0] - s0.centroid_mm[0], 2) + std::pow(s2.centroid_mm[1] - s0.centroid_mm[1], 2) +
                      std::pow(s2.centroid_mm[2] - s0.centroid_mm[2], 2));
        j["centroid_error_mm"] = ec;
        j["centroid_shift_end_mm"] = shift;
      }
      if (s2.voxels) {
        j["dice_simulated_vs_end"] = seg::dice(sim, std::uint8_t(l), *end, std::uint8_t(l));
        j["dice_start_vs_end"] = seg::dice(start_on_end, std::uint8_t(l), *end, std::uint8_t(l));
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
}

void report_surfaces(nlohmann::json& rep, const LabelVolume& start, const LabelVolume* end, const DisplacementField& field,
                     const ReportSink& sink) {
  std::vector<double> px, pz, pu;
  for (std::uint8_t l : {label::right_lung, label::left_lung, label::tumor}) {
    auto s = label_surface(start, l);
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
        else {
          d = {0, 0, 0};
          ++lost;
        }
      }
      moved.x[q] += d[0];
      moved.y[q] += d[1];
      moved.z[q] += d[2];
      lr[q] = d[0];
      ap[q] = d[1];
      si[q] = d[2];
      if (l != 4) {
        px.push_back(s.x[q]);
        pz.push_back(s.z[q]);
        pu.push_back(d[2]);
      }
    }
    if (unsupported)
      sink.warn(name + ": " + std::to_string(unsupported) + " of " + std::to_string(nv) + " surface vertices have no particle within " +
                mm(field.radius_mm()) + " mm; their motion is extended from particles up to " + mm(farthest) + " mm away" +
                (lost ? " (" + std::to_string(lost) + " farther than 50 mm keep zero)" : std::string()) +
                " (point array supported = 0 in surface_simulated_" + name + ".vtp)");
    nlohmann::json sj = {
        {"volume_start_mesh_ml", mesh_volume_ml(s)},
        {"volume_simulated_mesh_ml", mesh_volume_ml(moved)},
        {"unsupported_vertices", {{"count", unsupported}, {"of", nv}, {"beyond_50_mm", lost}, {"max_distance_to_particle_mm", farthest}}}};
    moved.arrays = {{"lr_displacement_mm", lr}, {"ap_displacement_mm", ap}, {"si_displacement_mm", si}, {"supported", supported}};
    Surface e;
    if (end) e = label_surface(*end, std::uint8_t(l));
    if (!e.x.empty()) {
      // Signed: negative where the moved vertex lies inside the end label.
      dist = distance_to_mesh(moved, e);
      for (std::size_t q = 0; q < nv; ++q)
        if (label_at(*end, {moved.x[q], moved.y[q], moved.z[q]}) == l) dist[q] = -dist[q];
      moved.arrays.push_back({"distance_to_end_surface_mm", dist});
      std::vector<double> both = distance_to_mesh(e, moved);
      for (double v : dist) both.push_back(std::fabs(v));
      sj["surface_distance_mm"] = stats(both);
      sj["volume_end_mesh_ml"] = mesh_volume_ml(e);
      sink.surface("surface_end_" + name + ".vtp", e);
    }
    sink.surface("surface_start_" + name + ".vtp", s);
    sink.surface("surface_simulated_" + name + ".vtp", moved);
    if (rep["labels"].contains(name)) rep["labels"][name].update(sj);
  }
  if (!px.empty()) {
    // At most 20,000 dots (1 vertex in k): more only overlap, and a DICOM CT's surfaces (250,000
    // vertices) made a 4.5 MB SVG that took 1.5 s to render.
    const std::size_t k = (px.size() + 19999) / 20000;
    std::string title = "SI displacement over the lung surface (coronal view, start positions)";
    if (k > 1) {
      std::size_t m = 0;
      for (std::size_t q = 0; q < px.size(); q += k, ++m) {
        px[m] = px[q];
        pz[m] = pz[q];
        pu[m] = pu[q];
      }
      px.resize(m);
      pz.resize(m);
      pu.resize(m);
      title += "; 1 vertex in " + std::to_string(k);
    }
    sink.plot("si_displacement_surface",
              scatter_colour_svg(title, "x (mm, patient left +)", "z (mm, superior +)", px, pz, pu, "u_SI (mm)"));
  }
}

void report_landmarks(nlohmann::json& rep, const std::vector<PointPair>& pairs, const DisplacementField& field, const LabelVolume* start,
                      const std::string& source, const ReportSink& sink) {
  std::vector<double> err, base;
  std::vector<LandmarkSample> samples;
  // Depth below the start surface and its normal, from the signed distance of the start labels'
  // tissue (voxelize's default kept labels: all but the airways): where each point lies against
  // what the drive is given.
  Volume<float> tissue_sdf;
  if (start) {
    LabelVolume tissue(start->grid);
    for (std::size_t v = 0; v < start->data.size(); ++v) tissue.data[v] = kept_label(start->data[v], {});
    tissue_sdf = seg::surface_signed_distance_mm(tissue);
  }
  std::size_t outside = 0, outside_tissue = 0;
  std::string rows = "name,x0_mm,y0_mm,z0_mm,x1_mm,y1_mm,z1_mm,predicted_x_mm,predicted_y_mm,predicted_z_mm,error_mm,no_motion_mm\n";
  for (const auto& p : pairs) {
    Vec3d d;
    // A point outside the start labels' tissue is still scored (by the particles' field).
    if (start && sample_trilinear(tissue_sdf, p.a) > 0) ++outside_tissue;
    if (!field.at(p.a, &d)) {
      ++outside;
      continue;
    }
    const Vec3d q{p.a[0] + d[0], p.a[1] + d[1], p.a[2] + d[2]};
    const double e = std::sqrt(std::pow(q[0] - p.b[0], 2) + std::pow(q[1] - p.b[1], 2) + std::pow(q[2] - p.b[2], 2));
    const double b = std::sqrt(std::pow(p.a[0] - p.b[0], 2) + std::pow(p.a[1] - p.b[1], 2) + std::pow(p.a[2] - p.b[2], 2));
    err.push_back(e);
    base.push_back(b);
    samples.push_back(landmark_sample(p.a, p.b, q, start ? &tissue_sdf : nullptr));
    char row[512];
    std::snprintf(row, sizeof row, "%s,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.4f,%.4f\n", p.name.c_str(), p.a[0], p.a[1], p.a[2],
                  p.b[0], p.b[1], p.b[2], q[0], q[1], q[2], e, b);
    rows += row;
  }
  if (err.empty()) throw InputError(source + ": no landmark lies inside the particle set");
  sink.text("landmark_errors.csv", rows);
  rep["landmarks"] = {{"error_mm", stats(err)}, {"no_motion_mm", stats(base)}, {"outside_particles", outside}};
  if (start) rep["landmarks"]["outside_start_tissue"] = outside_tissue;
  const double band = start ? 2 * std::max({start->grid.spacing[0], start->grid.spacing[1], start->grid.spacing[2]}) : 0;
  rep["landmarks"]["analysis"] = analyse_landmarks(samples, band, 5.0);
  if (start) {
    // Per label of the start labels at each point, when the points lie in more than one.
    std::map<std::uint8_t, std::vector<LandmarkSample>> by;
    for (const auto& q : samples) by[label_at(*start, q.start)].push_back(q);
    by.erase(0);
    if (by.size() > 1) {
      nlohmann::json per = nlohmann::json::object();
      for (const auto& [l, v] : by)
        if (v.size() >= 12) per[seg::label_name(l)] = analyse_landmarks(v, band, 5.0);
      rep["landmarks"]["analysis_by_label"] = per;
    }
  }
  sink.plot("landmark_displacement", displacement_plot_svg(samples));
  sink.info(analysis_line(rep["landmarks"]["analysis"], band));
  const double m = rep["landmarks"]["error_mm"]["mean"], b = rep["landmarks"]["no_motion_mm"]["mean"];
  sink.plot("landmark_errors", histogram_svg("Landmark error (" + std::to_string(err.size()) + " points)", "error (mm)", err, 30,
                                             {{"mean", m}, {"no-motion mean", b}}));
  sink.info("landmarks: mean error " + std::to_string(m) + " mm (no motion " + std::to_string(b) + " mm), " + std::to_string(outside) +
            " outside the particles" +
            (start ? ", " + std::to_string(outside_tissue) + " outside the start labels' tissue" : std::string()));
}

std::vector<std::string> drift_findings(const nlohmann::json& rep) {
  std::vector<std::string> out;
  if (rep.contains("labels"))
    for (const auto& [name, j] : rep["labels"].items()) {
      if (name == "tumor" || !j.contains("centroid_error_mm") || !j.contains("centroid_shift_end_mm")) continue;
      const double ec = j["centroid_error_mm"], shift = j["centroid_shift_end_mm"];
      if (ec > kDriftCentroidMm + kDriftCentroidFraction * shift)
        out.push_back(name + ": the simulated centroid lies " + mm(ec) + " mm from the end labels' (which moved " + mm(shift) +
                      " mm; allowed " + mm(kDriftCentroidMm) + " mm + " + mm(100 * kDriftCentroidFraction) +
                      " % of that): the body as a whole did not follow its targets");
    }
  if (rep.contains("landmarks") && rep["landmarks"].contains("error_mm")) {
    const double e = rep["landmarks"]["error_mm"]["mean"], b = rep["landmarks"]["no_motion_mm"]["mean"];
    if (e > b) out.push_back("the landmark error " + mm(e) + " mm exceeds no motion's " + mm(b) + " mm");
  }
  return out;
}

}  // namespace lungmps
