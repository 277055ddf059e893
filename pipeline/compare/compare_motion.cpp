// What lungmps-compare reports of the motion over time: the tumor's track, a run through phases
// and measured marker trajectories (pipeline/compare_report.hpp).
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

std::vector<std::array<double, 4>> report_tumor_track(nlohmann::json& rep, const std::string& tp, const ReportSink& sink) {
  std::vector<std::array<double, 4>> track;
  std::ifstream f(tp);
  std::string line;
  std::getline(f, line);
  const char* axes[] = {"LR (x)", "AP (y)", "SI (z)"};
  const char* cols[] = {"#1f77b4", "#2ca02c", "#d62728"};
  std::vector<Series> series;
  for (int a = 0; a < 3; ++a) series.push_back({std::string("tumor ") + axes[a], {}, {}, cols[a], false, false, {}});
  double tmax = 0, volume_change = 0;
  while (std::getline(f, line)) {
    if (line.find(",tumor,") == std::string::npos) continue;
    const auto v = split_csv_line(line);
    if (v.size() < 12) throw InputError(tp + ": a row has " + std::to_string(v.size()) + " fields, 12 expected");
    const double t = std::stod(v[0]);
    tmax = std::max(tmax, t);
    volume_change = std::stod(v[10]);
    track.push_back({t, std::stod(v[6]), std::stod(v[7]), std::stod(v[8])});
    for (int a = 0; a < 3; ++a) {
      series[std::size_t(a)].x.push_back(t);
      series[std::size_t(a)].y.push_back(std::stod(v[6 + std::size_t(a)]));
    }
  }
  // The particles' own figures at the end time, beside the warped labels' (which a stiff tumor
  // moves by whole voxels): the centroid shift, its error against the end labels' tumor, the volume.
  if (!track.empty() && rep.contains("tumor")) {
    auto& t = rep["tumor"];
    const auto& last = track.back();
    t["centroid_shift_particles_mm"] = {last[1], last[2], last[3]};
    t["volume_change_particles"] = volume_change;
    if (t.contains("centroid_shift_end_mm")) {
      double e2 = 0;
      for (int a = 0; a < 3; ++a) e2 += std::pow(last[std::size_t(a + 1)] - t["centroid_shift_end_mm"][std::size_t(a)].get<double>(), 2);
      t["centroid_error_particles_norm_mm"] = std::sqrt(e2);
    }
  }
  if (!series[0].x.empty()) {
    if (rep.contains("tumor") && rep["tumor"].contains("centroid_shift_end_mm"))
      for (int a = 0; a < 3; ++a)
        series.push_back({std::string("end CT ") + axes[a],
                          {tmax},
                          {rep["tumor"]["centroid_shift_end_mm"][std::size_t(a)].get<double>()},
                          cols[a],
                          true,
                          true,
                          {}});
    sink.plot("tumor_trajectory", line_plot_svg("Tumor centroid displacement over time (tumor_trajectory.csv)", "time (s)",
                                                "centroid displacement (mm)", series));
  }
  return track;
}

void report_phases(nlohmann::json& rep, const nlohmann::json& tp, const std::string& simdir, const LabelVolume* start,
                   const std::vector<std::string>& lm_files, const std::vector<std::array<double, 4>>& track,
                   const std::function<DisplacementField(const std::string&)>& state_field,
                   const std::function<LabelVolume(const std::string&)>& read_labels, const ReportSink& sink) {
  if (!start) throw UsageError(simdir + " ran through phases: give --start-labels (the phases' tumors are judged against its)");
  const auto c0 = seg::label_stats(*start, label::tumor);
  std::string csv =
      "phase,time_s,labels,tumor_shift_simulated_x_mm,tumor_shift_simulated_y_mm,tumor_shift_simulated_z_mm,"
      "tumor_shift_segmented_x_mm,tumor_shift_segmented_y_mm,tumor_shift_segmented_z_mm,tumor_error_mm,landmarks,landmark_error_mm,no_"
      "motion_mm\n";
  nlohmann::json rows = nlohmann::json::array();
  Series sim_si{"simulated SI (z)", {}, {}, "#d62728", false, false, {}}, sim_ap{"simulated AP (y)", {}, {}, "#2ca02c", false, false, {}};
  Series seg_si{"phases' tumor SI (z)", {}, {}, "#d62728", true, true, {}},
      seg_ap{"phases' tumor AP (y)", {}, {}, "#2ca02c", true, true, {}};
  for (const auto& r : track) {
    sim_si.x.push_back(r[0]), sim_si.y.push_back(r[3]);
    sim_ap.x.push_back(r[0]), sim_ap.y.push_back(r[2]);
  }
  std::vector<double> tumor_err;
  std::vector<Vec3d> seg_path{{0, 0, 0}};  // the phases' segmented tumor centroids, from the start's
  for (std::size_t k = 0; k < tp.size(); ++k) {
    const auto& ph = tp[k];
    if (ph["time_s"].is_null()) throw InputError(simdir + "/simulate.json: target phase " + std::to_string(k + 1) + " was not reached");
    const double t = ph["time_s"].get<double>();
    const std::string lf = ph["labels"].get<std::string>();
    sink.input("phase_labels_" + std::to_string(k + 1), lf);
    const auto seg_k = seg::label_stats(read_labels(lf), label::tumor);
    nlohmann::json row = {{"phase", k + 1}, {"time_s", t}, {"labels", lf}};
    std::string cells;
    char b[256];
    if (c0.voxels && seg_k.voxels && !track.empty()) {
      const Vec3d sim_shift = track_at(track, t);
      Vec3d seg_shift;
      double e2 = 0;
      for (int a = 0; a < 3; ++a) {
        seg_shift[std::size_t(a)] = seg_k.centroid_mm[std::size_t(a)] - c0.centroid_mm[std::size_t(a)];
        e2 += std::pow(sim_shift[std::size_t(a)] - seg_shift[std::size_t(a)], 2);
      }
      tumor_err.push_back(std::sqrt(e2));
      row["tumor_shift_simulated_mm"] = sim_shift;
      row["tumor_shift_segmented_mm"] = seg_shift;
      row["tumor_error_mm"] = std::sqrt(e2);
      std::snprintf(b, sizeof b, "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f", sim_shift[0], sim_shift[1], sim_shift[2], seg_shift[0], seg_shift[1],
                    seg_shift[2], std::sqrt(e2));
      cells = b;
      seg_path.push_back(seg_shift);
      seg_si.x.push_back(t), seg_si.y.push_back(seg_shift[2]);
      seg_ap.x.push_back(t), seg_ap.y.push_back(seg_shift[1]);
    } else {
      cells = ",,,,,,";
    }
    if (!lm_files.empty()) {
      if (!ph.contains("frame")) throw InputError(simdir + "/simulate.json: target phase " + std::to_string(k + 1) + " has no frame");
      sink.input("phase_landmarks_" + std::to_string(k + 1), lm_files[k]);
      const DisplacementField fk = state_field((std::filesystem::path(simdir) / ph["frame"].get<std::string>()).string());
      std::vector<double> err, base;
      for (const auto& p : read_point_pairs_csv(lm_files[k])) {
        Vec3d d;
        if (!fk.at(p.a, &d)) continue;
        double e = 0, n = 0;
        for (int a = 0; a < 3; ++a) {
          e += std::pow(p.a[std::size_t(a)] + d[std::size_t(a)] - p.b[std::size_t(a)], 2);
          n += std::pow(p.a[std::size_t(a)] - p.b[std::size_t(a)], 2);
        }
        err.push_back(std::sqrt(e));
        base.push_back(std::sqrt(n));
      }
      if (err.empty()) throw InputError(lm_files[k] + ": no landmark lies inside the particle set");
      row["landmarks"] = {{"error_mm", stats(err)}, {"no_motion_mm", stats(base)}};
      std::snprintf(b, sizeof b, ",%zu,%.3f,%.3f", err.size(), row["landmarks"]["error_mm"]["mean"].get<double>(),
                    row["landmarks"]["no_motion_mm"]["mean"].get<double>());
      cells += b;
    } else {
      cells += ",,,";
    }
    std::snprintf(b, sizeof b, "%zu,%.4f,", k + 1, t);
    csv += b + lf + "," + cells + "\n";
    rows.push_back(row);
  }
  sink.text("phases.csv", csv);
  rep["phases"] = {{"phases", rows}};
  if (!tumor_err.empty()) {
    rep["phases"]["tumor_error_mm"] = stats(tumor_err);
    sink.info("phases: tumor centroid error over " + std::to_string(tumor_err.size()) + " phases: mean " + mm(stats(tumor_err)["mean"]) +
              " mm, max " + mm(stats(tumor_err)["max"]) + " mm");
    sink.plot("tumor_cycle", line_plot_svg("Tumor centroid over the breathing cycle", "time (s)",
                                           "centroid displacement from the start (mm)", {sim_si, sim_ap, seg_si, seg_ap}));
    // Hysteresis: the loop the tumor traces over the cycle (way in and way out apart), simulated
    // (the track up to the last phase) and from the phases' segmented tumors.
    const double t_end = tp.back()["time_s"].get<double>();
    std::vector<Vec3d> sim_path;
    for (const auto& r : track)
      if (r[0] <= t_end + 1e-9) sim_path.push_back({r[1], r[2], r[3]});
    auto loop_json = [](const std::vector<Vec3d>& path) {
      nlohmann::json j;
      for (const auto& [name, across] : {std::pair<const char*, int>{"ap_si", 1}, {"lr_si", 0}}) {
        const auto h = hysteresis_loop(path, 2, across);
        j[name] = {
            {"area_mm2", h.area_mm2}, {"width_mm", h.width_mm}, {"width_at_si_mm", h.width_at_mm}, {"si_amplitude_mm", h.amplitude_mm}};
      }
      return j;
    };
    if (seg_path.size() == tp.size() + 1) {
      rep["phases"]["hysteresis"] = {{"simulated", loop_json(sim_path)},
                                     {"phases", loop_json(seg_path)},
                                     {"convention",
                                      "SI (z) against AP (y) and LR (x) of the tumor centroid from the start; width = "
                                      "way in minus way out at equal SI (over 10-90 % of the SI amplitude)"}};
      const auto& hs = rep["phases"]["hysteresis"];
      sink.info("hysteresis (AP against SI): simulated loop " + mm(hs["simulated"]["ap_si"]["area_mm2"].get<double>()) + " mm^2, width " +
                mm(hs["simulated"]["ap_si"]["width_mm"].get<double>()) + " mm; the phases' tumors " +
                mm(hs["phases"]["ap_si"]["area_mm2"].get<double>()) + " mm^2, width " +
                mm(hs["phases"]["ap_si"]["width_mm"].get<double>()) + " mm");
      Series sim_loop{"simulated", {}, {}, "#1f77b4", false, false, {}};
      Series seg_loop{"phases (segmented)", {}, {}, "#d62728", true, true, {}};
      for (const auto& p : sim_path) sim_loop.x.push_back(p[2]), sim_loop.y.push_back(p[1]);
      for (std::size_t k = 0; k < seg_path.size(); ++k) {
        seg_loop.x.push_back(seg_path[k][2]), seg_loop.y.push_back(seg_path[k][1]);
        seg_loop.point_labels.push_back(std::to_string(k % tp.size()));
      }
      sink.plot("tumor_loop", line_plot_svg("Tumor hysteresis over the cycle (phase numbers at the segmented points)",
                                            "SI displacement, z (mm)", "AP displacement, y (mm)", {sim_loop, seg_loop}));
    }
  }
}

void report_markers(nlohmann::json& rep, const MarkerSeries& meas, MarkerSeries simm, const std::string& source, const std::string& simcsv,
                    const std::vector<std::array<double, 4>>& track, const ReportSink& sink) {
  // The tumor's centroid (tumor_trajectory.csv) is a marker too: a measured trajectory named
  // "tumor" or "GTV" (an implanted marker in it, or the tumor tracked on 4D-CT) is judged
  // against it without placing a marker.
  if (!track.empty() && !simm.count("tumor")) simm["tumor"] = track;
  auto simulated = [&](std::string name) {
    auto it = simm.find(name);
    for (auto& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (it == simm.end() && (name == "tumor" || name == "gtv")) it = simm.find("tumor");
    return it;
  };
  if (simm.empty())
    throw InputError(source + ": the simulation has no markers (" + simcsv +
                     " is empty) and no tumor; give the markers to lungmps-voxelize --markers");
  nlohmann::json mj = nlohmann::json::object();
  std::vector<Series> series;
  const char* cols[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"};
  int ci = 0;
  for (const auto& [name, mv] : meas) {
    auto it = simulated(name);
    if (it == simm.end()) {
      std::string known;
      for (const auto& [k, v] : simm) known += (known.empty() ? "" : ", ") + k;
      throw InputError(source + ": marker " + name + " is not in the simulation (markers.csv and the tumor: " + known + ")");
    }
    const auto& sv = it->second;
    double se = 0, emax = 0;
    Series sm{name + " simulated SI", {}, {}, cols[ci % 4], false, false, {}},
        ms{name + " measured SI", {}, {}, cols[ci % 4], true, true, {}};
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
    for (const auto& r : sv) {
      sm.x.push_back(r[0]);
      sm.y.push_back(r[3]);
    }
    series.push_back(sm);
    series.push_back(ms);
    ++ci;
    mj[name] = {{"rmse_mm", std::sqrt(se / double(mv.size()))}, {"max_error_mm", emax}, {"samples", mv.size()}};
  }
  rep["markers"] = mj;
  sink.plot("marker_trajectories",
            line_plot_svg("Marker SI displacement: simulated and measured", "time (s)", "SI displacement (mm)", series));
}

}  // namespace lungmps
