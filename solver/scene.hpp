#pragma once
// The scene: validated JSON (schema_version 1) read into typed structs. Everything is chosen by
// name from one registry (registry.hpp); an unknown name fails and lists the known ones.
//
// {
//   "schema_version": 1,
//   "description": "...",
//   "formulation": {"type": "mps_song"} | {"type": "tl_corrected", "stress_model": "svk", "hourglass_alpha": 0.1, "gradient": "linear"},
//   "integrator": {"type": "semi_implicit", "safety": 0.5, "dt_s": 0 (auto), "viscosity_tolerance": 1e-3},
//   "time": {"end_s": 1.3},
//   "materials": {"lung": {"labels": [1, 2], "youngs_modulus_pa": 780, "poisson_ratio": 0.46,
//                          "density_kg_m3": 960, "viscosity_m2_s": 0.013}, ...},
//   "loads": [{"type": "bottom_pressure", "pressure_pa": 100, "profile": "smoothstep", "ramp_s": 1.3}, ...],
//   "constraints": [{"type": "rib_cage", "lr_mm": 2, "ap_mm": 4}, {"type": "fixed", "labels": [3]},
//                   {"type": "prescribed_displacement", "surface_only": true, "profile": "smoothstep", "ramp_s": 0.9}],
//   "output": {"frame_interval_s": 0.05, "marker_interval_s": 0.01, "checkpoint_every_steps": 0},
//   "stability": {"max_stretch": 3, "min_stretch": 0.2}
// }
#include <array>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "particles/config.hpp"
#include "particles/grid.hpp"
#include "solver/material.hpp"

namespace lungmps::solver {

// A load's time profile, parsed once (the scene's "profile" name to a kind): factor(t) is called
// per force evaluation and compares no strings.
struct Profile {
  enum class Kind { constant, linear, smoothstep, csv };
  Kind kind = Kind::smoothstep;
  double ramp_s = 1;
  std::vector<std::pair<double, double>> table;  // csv: (time s, factor)
  double factor(double t) const;
  static Kind kind_of(const std::string& name);  // "constant" | "linear" | "smoothstep" | "csv"
};

struct Region {
  std::vector<long> labels;               // empty: all
  bool has_box = false;
  std::array<double, 3> box_min_mm{0, 0, 0}, box_max_mm{0, 0, 0};
  double top_mm = 0;                      // > 0: only particles within this of their label's top (S)
  double bottom_mm = 0;                   // > 0: only particles within this of their label's bottom
};

struct LoadSpec {
  std::string type;
  double magnitude = 0;                   // Pa (surface loads)
  std::array<double, 3> vector{0, 0, 0};  // traction direction / body acceleration
  double max_angle_deg = 60;              // bottom_pressure: surfaces facing down within this angle
  double stiffness_pa_per_mm = 0;         // target_surface: traction per mm of distance to the target
  double max_pull_mm = 0;                 // target_surface: traction saturates beyond this (0: never)
  double support_exponent = 0;            // target_surface: |pull| <= face pull x (n_i/n_face)^p (0: no cap)
  double relief_ratio = 0;                // target_surface: pull fades as a pair nears the fold limits (0: off)
  std::string morph = "blend";            // target_surface: how the target moves, "blend" | "displacement"
  std::string distribution;               // surface_traction: "consistent" | "area" (default by formulation)
  bool radial = false;                    // surface_radial: along the radius from the label centroid
                                          // (the seeds) instead of the consistent surface normal
  Region region;
  Profile profile;
};

struct ConstraintSpec {
  std::string type;
  Region region;
  std::string components = "xyz";         // fixed
  bool surface_only = true;               // rib_cage, prescribed_displacement
  double lr_mm = 2, ap_mm = 4;            // rib_cage caps
  Profile profile;                        // prescribed_displacement: the fraction of the field applied at t
  bool include_open = false;              // prescribed_displacement: also the open surface (surface == 2)
};

// target_surface: per label, the signed distance (mm, negative inside) to the end-state surface of
// that label, on an image grid in the patient frame (computed by the caller, e.g. from the
// end-inspiration label map). The solver samples it; it never reads images itself.
//
// Optional start_sdf_mm (same labels, same order): the signed distance to the start surface of each
// label. Given, the target surface moves from the start to the end surface as the load's profile
// goes from 0 to 1 (the level sets of (1 - s) d_start + s d_end) at a constant stiffness, so every
// particle stays close to its moving target and is never pulled across the body towards a far end
// surface; not given, the end surface is the target from the start and the profile ramps the
// stiffness instead.
//
// Optional via_sdf_mm (needs start_sdf_mm): targets passed on the way, each one field per label in
// the labels' order: the target moves start -> via[0] -> ... -> via[m-1] -> end, each leg over an
// equal share of the profile (leg k while the profile is in [k, k+1] / (m + 1)), so that one run
// goes through the phases of a breathing cycle.
struct TargetSurfaces {
  std::vector<std::uint8_t> labels;
  std::vector<Volume<float>> sdf_mm;
  std::vector<Volume<float>> start_sdf_mm;
  std::vector<std::vector<Volume<float>>> via_sdf_mm;
  // Optional: distance (mm) to the airways; particles closer than `clearance_mm` at the start are
  // not pulled (the hila are tethered by the bronchi, not by the pleura).
  Volume<float> airway_distance_mm;
  double clearance_mm = 0;
  // The position of label l in `labels` (and its fields), labels.size() where it has none.
  std::size_t index_of(std::uint8_t l) const {
    std::size_t k = 0;
    while (k < labels.size() && labels[k] != l) ++k;
    return k;
  }
};

struct SceneConfig {
  int schema_version = 1;
  std::string description;
  std::string formulation = "mps_song";
  std::string stress_model = "svk";
  double hourglass_alpha = 0.1;
  std::string gradient = "linear";  // tl_corrected: "linear" | "quadratic"
  std::string integrator = "semi_implicit";
  double safety = 0.5;
  double dt_s = 0;                        // 0: automatic
  double end_time_s = 1;
  double relax_tolerance = 1e-6;          // relax: stop when the residual force falls below this x load
  double viscosity_tolerance = 1e-3;      // semi_implicit: relative residual of the viscosity CG
  long relax_max_steps = 200000;
  std::vector<Material> materials;
  std::vector<std::vector<long>> material_labels;
  std::vector<LoadSpec> loads;
  std::vector<ConstraintSpec> constraints;
  double frame_interval_s = 0.05;
  double marker_interval_s = 0.01;
  long checkpoint_every_steps = 0;        // 0: at each frame
  double max_stretch = 3, min_stretch = 0.2;
  nlohmann::json effective;               // the effective scene, defaults filled in
};

// Reads and validates; errors name the file and the key. `base_dir` resolves relative CSV paths.
SceneConfig read_scene(const nlohmann::json& doc, const std::string& source, const std::string& base_dir);
SceneConfig read_scene_file(const std::string& path);

}  // namespace lungmps::solver
