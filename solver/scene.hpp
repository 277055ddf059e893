#pragma once
// The scene: validated JSON (schema_version 1) read into typed structs. Everything is chosen by
// name from one registry (registry.hpp), whose entries read their own keys; an unknown name fails
// and lists the known ones.
//
// {
//   "schema_version": 1,
//   "description": "...",
//   "formulation": {"type": "mps_song", "spin_viscosity": false}
//                | {"type": "tl_corrected", "stress_model": "svk", "hourglass_alpha": 0.1, "gradient": "linear"},
//   "integrator": {"type": "semi_implicit", "safety": 0.5, "dt_s": 0 (auto), "viscosity_tolerance": 1e-3},
//   "time": {"end_s": 1.3},
//   "materials": {"lung": {"labels": [1, 2], "youngs_modulus_pa": 780, "poisson_ratio": 0.46,
//                          "density_kg_m3": 960, "viscosity_m2_s": 0.013}, ...},
//   "loads": [{"type": "bottom_pressure", "pressure_pa": 100, "profile": "smoothstep", "ramp_s": 1.3}, ...],
//   "constraints": [{"type": "rib_cage", "lr_mm": 2, "ap_mm": 4}, {"type": "fixed", "labels": [3]},
//                   {"type": "prescribed_displacement", "surface_only": true, "profile": "smoothstep", "ramp_s": 0.9}],
//   "initial": [{"type": "velocity", "velocity_m_s": [0, 0, 1e-3], "labels": [1]}],
//   "growth": [{"type": "isotropic", "labels": [1, 2], "volume_ratio": 0, "profile": "smoothstep", "ramp_s": 0.9}],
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
  // The largest |factor| over all times (1 for the ramps; a csv table's largest entry).
  double max_factor() const;
  // d factor / dt at t by central differences over +-h (one-sided at t < h).
  double rate(double t, double h) const {
    const double lo = t - h > 0 ? t - h : 0.0;
    return (factor(t + h) - factor(lo)) / (t + h - lo);
  }
  static Kind kind_of(const std::string& name);  // "constant" | "linear" | "smoothstep" | "csv"
};

struct Region {
  std::vector<long> labels;  // empty: all
  bool has_box = false;
  std::array<double, 3> box_min_mm{0, 0, 0}, box_max_mm{0, 0, 0};
  double top_mm = 0;                             // > 0: only particles within this of their label's top (S)
  double bottom_mm = 0;                          // > 0: only particles within this of their label's bottom
  double top_fraction = 0, bottom_fraction = 0;  // > 0: the same, as a fraction of the label's superior extent
};

class Load;
class Constraint;
struct BuildContext;
struct State;
struct SceneConfig;

// A load as the scene names it: its type, region and time profile; its own keys live in the spec
// its registry entry reads (loads/*.hpp), and build() makes the load the simulation evaluates.
struct LoadSpec {
  std::string type;
  Region region;
  Profile profile;
  virtual ~LoadSpec() = default;
  virtual std::unique_ptr<Load> build(BuildContext& ctx) const = 0;
};

// A constraint as the scene names it (constraints/*.hpp), the same way.
struct ConstraintSpec {
  std::string type;
  Region region;
  virtual ~ConstraintSpec() = default;
  virtual std::unique_ptr<Constraint> build(BuildContext& ctx) const = 0;
  // The shortest a reference pair of its region can get, as a fraction of its length (0: no floor;
  // compression_limit): the fold forecast does not warn of a limit the constraint keeps it from.
  virtual double compression_floor() const { return 0; }
};

// A growth (growth/*.cpp): sets the model's stress-free stretch per particle (Model::growth).
struct GrowthSpec {
  std::string type;
  Region region;
  Profile profile;
  virtual ~GrowthSpec() = default;
  virtual void build(BuildContext& ctx) const = 0;
};

// An initial condition (initial/*.cpp): set on the state at rest before the first step.
struct InitialSpec {
  std::string type;
  Region region;
  virtual ~InitialSpec() = default;
  // The velocities of the region's particles (SI; components the constraints hold stay zero).
  virtual void apply(const BuildContext& ctx, State& s) const = 0;
};

// What a part's reader sees besides its own keys: the scene read so far (formulation, integrator,
// time) and the folder relative paths are resolved in.
struct SceneReadContext {
  const SceneConfig& scene;
  std::string base_dir;
};

// The keys every region-selecting part shares: labels, box_min_mm/box_max_mm, top_mm, bottom_mm,
// top_fraction, bottom_fraction.
Region read_region(ConfigReader& r);
// A required vector of 3 numbers (a direction, an acceleration, a velocity).
std::array<double, 3> required_vector3(ConfigReader& r, const std::string& key, const std::string& help);
// profile, ramp_s, profile_csv (relative to base_dir).
Profile read_profile(ConfigReader& r, double end_s, const std::string& base_dir);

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
  // Optional (with start_sdf_mm, one per label in the labels' order): each label's global map from
  // the start to the end state, y = A (x - centre) + centre + t (mm; lungmps-align). target_surface's
  // morph "affine" carries the start surface along it (the map at profile s: A_s = I + s (A - I), t_s =
  // s t) and growth "isotropic" with volume_ratio "alignment" inflates each label by its det A.
  struct Affine {
    Mat3d A{1, 0, 0, 0, 1, 0, 0, 0, 1};
    Vec3d t{0, 0, 0}, centre{0, 0, 0};
    double det() const {
      return A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6]) + A[2] * (A[3] * A[7] - A[4] * A[6]);
    }
  };
  std::vector<Affine> alignment;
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
  bool spin_viscosity = false;      // mps_song: the viscosity also on the spins (Viscosity::relax_spins)
  std::string integrator = "semi_implicit";
  double safety = 0.5;
  double dt_s = 0;  // 0: automatic
  double end_time_s = 1;
  double relax_tolerance = 1e-6;      // relax: stop when the residual force falls below this x load
  double viscosity_tolerance = 1e-3;  // semi_implicit: relative residual of the viscosity CG
  long relax_max_steps = 200000;
  std::vector<Material> materials;
  std::vector<std::vector<long>> material_labels;
  std::vector<std::shared_ptr<const LoadSpec>> loads;
  std::vector<std::shared_ptr<const ConstraintSpec>> constraints;
  std::vector<std::shared_ptr<const InitialSpec>> initial;
  std::vector<std::shared_ptr<const GrowthSpec>> growth;
  double frame_interval_s = 0.05;
  double marker_interval_s = 0.01;
  long checkpoint_every_steps = 0;  // 0: at each frame
  double max_stretch = 3, min_stretch = 0.2;
  nlohmann::json effective;  // the effective scene, defaults filled in
  // The loads of one kind (e.g. TargetSurfaceSpec), in scene order.
  template <class Spec>
  std::vector<const Spec*> loads_of() const {
    std::vector<const Spec*> v;
    for (const auto& l : loads)
      if (const auto* p = dynamic_cast<const Spec*>(l.get())) v.push_back(p);
    return v;
  }
};

// Reads and validates; errors name the file and the key. `base_dir` resolves relative CSV paths.
SceneConfig read_scene(const nlohmann::json& doc, const std::string& source, const std::string& base_dir);
SceneConfig read_scene_file(const std::string& path);

}  // namespace lungmps::solver
