#include "pipeline/simulate/alignment.hpp"

#include <cmath>
#include <fstream>
#include <limits>

#include "particles/config.hpp"
#include "particles/error.hpp"
#include "particles/labels.hpp"
#include "particles/format.hpp"

namespace lungmps {

namespace {

nlohmann::json matrix_json(const Mat3d& A) { return nlohmann::json::array({{A[0], A[1], A[2]}, {A[3], A[4], A[5]}, {A[6], A[7], A[8]}}); }
nlohmann::json vec_json(const Vec3d& v) { return nlohmann::json::array({v[0], v[1], v[2]}); }

nlohmann::json parts_json(const seg::AffineMap& m) {
  const auto pr = seg::decompose(m);
  Mat3d ax = pr.stretch_axes;
  nlohmann::json axes = nlohmann::json::array();
  for (int c = 0; c < 3; ++c) axes.push_back({ax[std::size_t(c)], ax[std::size_t(3 + c)], ax[std::size_t(6 + c)]});
  return {{"translation_mm", vec_json(m.t)},
          {"rotation_deg", pr.rotation_deg},
          {"rotation_axis", vec_json(pr.rotation_axis)},
          {"stretches", vec_json(pr.stretches)},
          {"stretch_axes", axes},
          {"volume_ratio", pr.volume_ratio}};
}

Vec3d read_vec(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw InputError(where + ": must be 3 numbers");
  Vec3d v;
  for (std::size_t a = 0; a < 3; ++a) {
    if (!j[a].is_number()) throw InputError(where + ": must be 3 numbers");
    v[a] = j[a].get<double>();
    if (!std::isfinite(v[a])) throw InputError(where + ": not finite");
  }
  return v;
}

}  // namespace

nlohmann::json alignment_json(const std::vector<seg::LabelAlignment>& al, const std::string& start_file, const std::string& end_file) {
  nlohmann::json labels = nlohmann::json::array();
  for (const auto& la : al) {
    const auto& m = la.map();
    nlohmann::json stages = nlohmann::json::array();
    for (const auto& st : la.stages)
      stages.push_back({{"name", st.name},
                        {"matrix", matrix_json(st.map.A)},
                        {"translation_mm", vec_json(st.map.t)},
                        {"surface_mismatch_rms_mm", st.rms_mm},
                        {"surface_mismatch_mean_abs_mm", st.mean_abs_mm},
                        {"inlier_fraction", st.inlier_fraction},
                        {"dice", st.dice},
                        {"iterations", st.iterations}});
    labels.push_back({{"label", la.label},
                      {"name", label_key(la.label)},
                      {"matrix", matrix_json(m.A)},
                      {"translation_mm", vec_json(m.t)},
                      {"centre_mm", vec_json(m.centre)},
                      {"parts", parts_json(m)},
                      {"start_ml", la.start_ml},
                      {"end_ml", la.end_ml},
                      {"start_centroid_mm", vec_json(la.start_centroid)},
                      {"end_centroid_mm", vec_json(la.end_centroid)},
                      {"surface_points", {la.start_points, la.end_points}},
                      {"dice_before", la.dice_before},
                      {"stages", stages}});
  }
  return {{"format", "lungmps-alignment"},
          {"version", 1},
          {"convention", "y = A (x - centre) + centre + t: the start point x (mm, LPS) lies at y in the end map"},
          {"start_labels", start_file},
          {"end_labels", end_file},
          {"labels", labels}};
}

std::vector<LabelMap> read_alignment(const std::string& path) {
  const auto doc = read_json_file(path);
  if (!doc.is_object() || doc.value("format", "") != "lungmps-alignment")
    throw InputError(path + ": not an alignment file (no \"format\": \"lungmps-alignment\"; lungmps-align writes one)");
  if (doc.value("version", 0) != 1) throw InputError(path + ": alignment file version " + doc["version"].dump() + " (this build reads 1)");
  if (!doc.contains("labels") || !doc["labels"].is_array() || doc["labels"].empty()) throw InputError(path + ": \"labels\" holds no map");
  std::vector<LabelMap> out;
  for (std::size_t k = 0; k < doc["labels"].size(); ++k) {
    const auto& e = doc["labels"][k];
    const std::string where = path + ": labels[" + std::to_string(k) + "]";
    if (!e.is_object() || !e.contains("label") || !e["label"].is_number_integer() || e["label"].get<long>() < 1 ||
        e["label"].get<long>() > 255)
      throw InputError(where + ".label: must be an integer label in [1, 255]");
    LabelMap lm;
    lm.label = std::uint8_t(e["label"].get<long>());
    for (const auto& o : out)
      if (o.label == lm.label) throw InputError(where + ": label " + std::to_string(lm.label) + " is given twice");
    if (!e.contains("matrix") || !e["matrix"].is_array() || e["matrix"].size() != 3)
      throw InputError(where + ".matrix: must be 3 rows of 3");
    for (std::size_t r = 0; r < 3; ++r) {
      const auto row = read_vec(e["matrix"][r], where + ".matrix[" + std::to_string(r) + "]");
      for (std::size_t c = 0; c < 3; ++c) lm.map.A[3 * r + c] = row[c];
    }
    lm.map.t = read_vec(e.value("translation_mm", nlohmann::json()), where + ".translation_mm");
    lm.map.centre = read_vec(e.value("centre_mm", nlohmann::json()), where + ".centre_mm");
    const double d = lm.map.det();
    if (!(d > 1e-3)) throw InputError(where + ".matrix: det " + format_number(d, 6) + " (a map must keep the body's volume positive)");
    out.push_back(lm);
  }
  return out;
}

const seg::AffineMap& map_at(const std::vector<seg::LabelAlignment>& al, const LabelVolume& start, const Vec3d& p) {
  std::size_t lin;
  if (start.grid.nearest_voxel(p, &lin))
    for (const auto& la : al)
      if (la.label == start.data[lin]) return la.map();
  std::size_t best = 0;
  double bd = std::numeric_limits<double>::max();
  for (std::size_t k = 0; k < al.size(); ++k) {
    if (al[k].label == label::tumor && al.size() > 1) continue;
    double d = 0;
    for (int a = 0; a < 3; ++a) d += std::pow(p[std::size_t(a)] - al[k].start_centroid[std::size_t(a)], 2);
    if (d < bd) bd = d, best = k;
  }
  return al[best].map();
}

nlohmann::json alignment_results(const std::vector<seg::LabelAlignment>& al, const LabelVolume& start, const std::vector<PointPair>& pairs,
                                 const std::function<void(const std::string&)>& info) {
  nlohmann::json per = nlohmann::json::object();
  for (const auto& la : al) {
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& st : la.stages)
      stages[st.name] = {{"dice", st.dice}, {"surface_mismatch_rms_mm", st.rms_mm}, {"inlier_fraction", st.inlier_fraction}};
    const auto pr = seg::decompose(la.map());
    per[label_key(la.label)] = {{"label", la.label}, {"start_ml", la.start_ml},      {"end_ml", la.end_ml}, {"dice_before", la.dice_before},
                                {"stages", stages},  {"parts", parts_json(la.map())}};
    info("align: label " + std::to_string(la.label) + " (" + label_key(la.label) + "): translation (" + format_number(la.map().t[0], 2) +
         ", " + format_number(la.map().t[1], 2) + ", " + format_number(la.map().t[2], 2) + ") mm, rotation " +
         format_number(pr.rotation_deg, 2) + " deg, stretches " + format_number(pr.stretches[0], 3) + " / " +
         format_number(pr.stretches[1], 3) + " / " + format_number(pr.stretches[2], 3) + ", volume x" + format_number(pr.volume_ratio, 3) +
         " (the masks' " + format_number(la.end_ml / std::max(la.start_ml, 1e-9), 3) + "), Dice " + format_number(la.dice_before, 3) +
         " -> " + format_number(la.stages.back().dice, 3));
  }
  nlohmann::json res = {{"labels", per}};
  if (!pairs.empty()) {
    nlohmann::json lm = nlohmann::json::object();
    double none = 0;
    for (const auto& p : pairs) {
      double d = 0;
      for (int a = 0; a < 3; ++a) d += std::pow(p.b[std::size_t(a)] - p.a[std::size_t(a)], 2);
      none += std::sqrt(d);
    }
    none /= double(pairs.size());
    lm["count"] = pairs.size();
    lm["no_motion_mm_mean"] = none;
    std::string line;
    for (std::size_t s = 0; s < al.front().stages.size(); ++s) {
      double e = 0;
      for (const auto& p : pairs) {
        std::size_t lin;
        const seg::AffineMap* m = &map_at(al, start, p.a);
        // The stage s of the label that applies here (a label with fewer stages: its last).
        for (const auto& la : al)
          if (&la.map() == m) m = &la.stages[std::min(s, la.stages.size() - 1)].map;
        (void)lin;
        const auto y = m->apply(p.a);
        double d = 0;
        for (int a = 0; a < 3; ++a) d += std::pow(y[std::size_t(a)] - p.b[std::size_t(a)], 2);
        e += std::sqrt(d);
      }
      e /= double(pairs.size());
      lm[al.front().stages[s].name + "_mm_mean"] = e;
      line += (line.empty() ? "" : ", ") + al.front().stages[s].name + " " + format_number(e, 3);
    }
    res["landmarks"] = lm;
    info("align: landmark error " + line + " mm (no motion " + format_number(none, 3) + " mm, " + std::to_string(pairs.size()) +
         " points)");
  }
  return res;
}

}  // namespace lungmps
