#include "solver/scene.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "particles/error.hpp"
#include "solver/registry.hpp"

namespace lungmps::solver {

Profile::Kind Profile::kind_of(const std::string& name) {
  if (name == "constant") return Kind::constant;
  if (name == "linear") return Kind::linear;
  if (name == "smoothstep") return Kind::smoothstep;
  if (name == "csv") return Kind::csv;
  throw UsageError("profile '" + name + "' is not known (known: constant, linear, smoothstep, csv)");
}

double Profile::factor(double t) const {
  switch (kind) {
    case Kind::constant: return 1;
    case Kind::linear: return ramp_s > 0 ? std::clamp(t / ramp_s, 0.0, 1.0) : 1.0;
    case Kind::smoothstep:
      if (ramp_s <= 0 || t >= ramp_s) return 1;
      if (t <= 0) return 0;
      return 0.5 * (1 - std::cos(3.14159265358979323846 * t / ramp_s));
    case Kind::csv: break;
  }
  // csv: piecewise linear, held constant outside the table.
  if (table.empty()) return 1;
  if (t <= table.front().first) return table.front().second;
  if (t >= table.back().first) return table.back().second;
  auto it = std::upper_bound(table.begin(), table.end(), t, [](double a, const auto& p) { return a < p.first; });
  const auto& b = *it;
  const auto& a = *(it - 1);
  return a.second + (b.second - a.second) * (t - a.first) / (b.first - a.first);
}

namespace {

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

std::string known_type(ConfigReader& r, const std::vector<std::string>& names, const std::string& what) {
  if (!r.has("type")) r.fail("type", "is required (" + what + ": one of " + join(names) + ")");
  const std::string t = r.text("type", "");
  if (std::find(names.begin(), names.end(), t) == names.end())
    r.fail("type", "= \"" + t + "\" is not a known " + what + " (known: " + join(names) + ")");
  return t;
}

Region read_region(ConfigReader& r) {
  Region g;
  g.labels = r.integers("labels", {}, 1, 255, "labels this applies to (empty: all)");
  if (r.has("box_min_mm") || r.has("box_max_mm")) {
    const auto lo = r.numbers("box_min_mm", {-1e9, -1e9, -1e9}, 3, Range::any(), "region box corner (mm)");
    const auto hi = r.numbers("box_max_mm", {1e9, 1e9, 1e9}, 3, Range::any(), "region box corner (mm)");
    g.has_box = true;
    for (int a = 0; a < 3; ++a) {
      g.box_min_mm[std::size_t(a)] = lo[std::size_t(a)];
      g.box_max_mm[std::size_t(a)] = hi[std::size_t(a)];
      if (hi[std::size_t(a)] < lo[std::size_t(a)]) r.fail("box_max_mm", "is below box_min_mm");
    }
  }
  g.top_mm = r.number("top_mm", 0, Range::non_negative(), "only particles within this of their label's most superior particle (0: off)");
  g.bottom_mm = r.number("bottom_mm", 0, Range::non_negative(), "only particles within this of their label's most inferior particle (0: off)");
  return g;
}

Profile read_profile(ConfigReader& r, double end_s, const std::string& base_dir) {
  Profile p;
  p.kind = Profile::kind_of(r.choice("profile", "smoothstep", {"constant", "linear", "smoothstep", "csv"}, "time profile of the load factor"));
  p.ramp_s = r.number("ramp_s", end_s, Range::non_negative(), "ramp duration for linear and smoothstep");
  const std::string csv = r.text("profile_csv", "", "CSV of time_s,factor for profile csv");
  if (p.kind == Profile::Kind::csv) {
    if (csv.empty()) r.fail("profile_csv", "is required with profile \"csv\"");
    const std::string path = std::filesystem::path(csv).is_absolute() ? csv : (std::filesystem::path(base_dir) / csv).string();
    std::ifstream f(path);
    if (!f) r.fail("profile_csv", "= \"" + csv + "\": cannot open " + path);
    std::string line;
    int ln = 0;
    while (std::getline(f, line)) {
      ++ln;
      if (line.empty() || line[0] == '#') continue;
      std::replace(line.begin(), line.end(), ',', ' ');
      std::istringstream is(line);
      double t, v;
      if (!(is >> t >> v)) {
        if (ln == 1) continue;  // header
        r.fail("profile_csv", ": " + path + ":" + std::to_string(ln) + " is not 'time_s,factor'");
      }
      if (!std::isfinite(t) || !std::isfinite(v)) r.fail("profile_csv", ": " + path + ":" + std::to_string(ln) + " holds a non-finite number");
      if (!p.table.empty() && t <= p.table.back().first)
        r.fail("profile_csv", ": " + path + ":" + std::to_string(ln) + ": times must increase");
      p.table.push_back({t, v});
    }
    if (p.table.empty()) r.fail("profile_csv", ": " + path + " has no rows");
  }
  return p;
}

}  // namespace

SceneConfig read_scene(const nlohmann::json& doc, const std::string& source, const std::string& base_dir) {
  SceneConfig sc;
  ConfigReader r(doc, source);
  if (!r.has("schema_version")) r.fail("schema_version", "is required (1)");
  sc.schema_version = int(r.integer("schema_version", 1, 1, 1, "scene file format version"));
  sc.description = r.text("description", "", "free text: where the scene comes from");

  {
    auto f = r.child("formulation");
    sc.formulation = f.has("type") ? known_type(f, formulation_names(), "formulation") : f.text("type", "mps_song");
    if (sc.formulation == "tl_corrected") {
      sc.stress_model = f.choice("stress_model", "svk", stress_model_names(), "PK1 stress model");
      sc.hourglass_alpha = f.number("hourglass_alpha", 0.1, Range::closed(0, 10), "Ganzenmueller penalty (0: off)");
      sc.gradient = f.choice("gradient", "linear", {"linear", "quadratic", "quadratic_cell"},
                             "kernel-gradient correction: linear (first-order), quadratic (exact for quadratic fields: no soft surface layer), "
                             "quadratic_cell (also each cell's strain gradient in the energy: beams in bending at few particles across)");
    }
    f.finish();
  }
  {
    auto t = r.child("time", true);
    sc.end_time_s = t.required_number("end_s", Range::positive(), "simulated time (s)");
    t.finish();
  }
  {
    auto g = r.child("integrator");
    sc.integrator = g.has("type") ? known_type(g, integrator_names(), "integrator") : g.text("type", "semi_implicit");
    sc.safety = g.number("safety", 0.5, Range::open(0, 1), "fraction of the stability limit used for dt");
    sc.dt_s = g.number("dt_s", 0, Range::non_negative(), "time step (0: automatic from the stability limits)");
    if (sc.integrator == "semi_implicit")
      sc.viscosity_tolerance = g.number("viscosity_tolerance", 1e-3, Range::open(0, 0.1),
                                        "relative residual of the implicit viscosity solve (CG) at convergence");
    if (sc.integrator == "relax") {
      sc.relax_tolerance = g.number("tolerance", 1e-6, Range::open(0, 1), "residual force / load force at convergence");
      sc.relax_max_steps = g.integer("max_steps", 200000, 1, 100000000, "step limit");
    }
    g.finish();
  }
  {
    auto ms = r.child("materials", true);
    const auto names = ms.keys();
    if (names.empty()) ms.fail("", "must name at least one material");
    std::vector<long> seen;
    for (const auto& name : names) {
      auto m = ms.child(name);
      Material mt;
      mt.name = name;
      const auto labels = m.integers("labels", {}, 1, 255, "particle labels with this material");
      if (labels.empty()) m.fail("labels", "is required (a non-empty list of labels)");
      for (long l : labels) {
        if (std::find(seen.begin(), seen.end(), l) != seen.end()) m.fail("labels", "gives label " + std::to_string(l) + " a second material");
        seen.push_back(l);
      }
      mt.youngs_modulus_pa = m.required_number("youngs_modulus_pa", Range::positive(), "Young's modulus E (Pa)");
      mt.poisson_ratio = m.required_number("poisson_ratio", Range::open(-1, 0.5), "Poisson's ratio (0.5 or more: incompressible, not allowed)");
      mt.density_kg_m3 = m.required_number("density_kg_m3", Range::positive(), "density (kg/m^3)");
      mt.viscosity_m2_s = m.number("viscosity_m2_s", 0, Range::non_negative(), "kinematic Kelvin-Voigt viscosity kappa (m^2/s); eta = rho kappa");
      mt.ct_stiffness_exponent =
          m.number("ct_stiffness_exponent", 0, Range::closed(0, 4),
                   "tissue from the CT (0: off; needs particles voxelized with --ct): E_i = E (f_i / f_ref)^p and rho_i = 1000 f_i "
                   "kg/m^3 (density_kg_m3 unused), f = (HU + 1000) / 1000 the tissue fraction (clamped to [0.02, 1.2]), f_ref "
                   "the median over the material's particles; 2 is the foam law E ~ rho^2 (Gibson & Ashby)");
      m.finish();
      sc.materials.push_back(mt);
      sc.material_labels.push_back(labels);
    }
    ms.finish();
  }
  for (auto& l : r.children("loads")) {
    LoadSpec ld;
    ld.type = known_type(l, load_names(), "load");
    if (ld.type == "surface_radial") {
      ld.magnitude = l.required_number("traction_pa", Range::any(), "outward traction on the surface (Pa)");
      ld.radial = l.choice("direction", "normal", {"normal", "radial"},
                           "normal: consistent pleural pressure; radial: along the radius from the label centroid (seeds)") == "radial";
    } else if (ld.type == "bottom_pressure") {
      ld.magnitude = l.required_number("pressure_pa", Range::any(), "outward pressure on the lower surface (Pa)");
      ld.max_angle_deg = l.number("max_angle_deg", 60, Range::open(0, 90), "surfaces whose outward normal is within this angle of inferior");
    } else if (ld.type == "surface_traction") {
      ld.magnitude = l.required_number("traction_pa", Range::any(), "traction magnitude (Pa)");
      const auto d = l.numbers("direction", {}, 3, Range::any(), "traction direction (patient frame)");
      if (d.size() != 3) l.fail("direction", "is required (3 numbers)");
      const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      if (!(n > 0)) l.fail("direction", "must not be zero");
      ld.vector = {d[0] / n, d[1] / n, d[2] / n};
      ld.distribution = l.choice("distribution", sc.formulation == "mps_song" ? "area" : "consistent", {"consistent", "area"},
                                 "consistent: the nodal forces of the uniform uniaxial stress (exact for tl_corrected); area: the "
                                 "traction times each surface particle's face area (for mps_song, whose surface is not first-order "
                                 "consistent)");
    } else if (ld.type == "target_surface") {
      ld.stiffness_pa_per_mm = l.required_number("stiffness_pa_per_mm", Range::positive(),
                                                 "traction (Pa) per mm between a surface particle and its label's target surface");
      ld.max_pull_mm = l.number("max_pull_mm", 0, Range::non_negative(),
                                "the traction saturates at stiffness x this distance (mm; 0: no limit), so that a particle whose "
                                "target disagrees with its neighbours' (a thin wedge of tissue, a fold) is not crushed");
      ld.support_exponent = l.number("support_exponent", 0, Range::closed(0, 4),
                                     "the pull on a particle never exceeds a flat face particle's saturated pull (stiffness x "
                                     "max_pull_mm x dl^2) times (n_i / n_face)^p, n_i its reference number density and n_face the "
                                     "median of the pulled surface: a corner or ridge particle, whose area is large and whose support "
                                     "small, is not pulled off the body (0: no cap)");
      ld.relief_ratio = l.number("relief_ratio", 0, Range::half_open(0, 1),
                                 "strain relief: the pull on a particle fades linearly to zero as its most compressed pair goes "
                                 "from this ratio of its reference length to the stability limit min_stretch (and its most "
                                 "stretched pair from 1 / this ratio to max_stretch), so that tissue the target would crush or "
                                 "tear lags its target instead of stopping the run (0: off)");
      ld.morph = l.text("morph", "blend",
                        "how the target moves from the start to the end surface: blend (the level sets of (1 - s) d_start + "
                        "s d_end) or displacement (the start surface carried by s u of --target-displacement, a registration "
                        "of the two label maps, handing over to the end surface as s^4: an edge that moves further than it is "
                        "thick moves instead of thinning)");
      if (ld.morph != "blend" && ld.morph != "displacement")
        l.fail("morph", "= \"" + ld.morph + "\" is not one of: blend, displacement");
    } else if (ld.type == "body_force") {
      const auto g = l.numbers("acceleration_m_s2", {}, 3, Range::any(), "body acceleration (m/s^2, patient frame)");
      if (g.size() != 3) l.fail("acceleration_m_s2", "is required (3 numbers)");
      ld.vector = {g[0], g[1], g[2]};
    }
    ld.region = read_region(l);
    ld.profile = read_profile(l, sc.end_time_s, base_dir);
    l.finish();
    sc.loads.push_back(ld);
  }
  for (auto& c : r.children("constraints")) {
    ConstraintSpec cs;
    cs.type = known_type(c, constraint_names(), "constraint");
    if (cs.type == "fixed") {
      cs.components = c.text("components", "xyz", "prescribed (zero) displacement components: any of x, y, z");
      if (cs.components.empty() || cs.components.find_first_not_of("xyz") != std::string::npos)
        c.fail("components", "= \"" + cs.components + "\" must be letters from x, y, z");
    } else if (cs.type == "prescribed_displacement") {
      cs.surface_only = c.boolean("surface_only", true,
                                  "true: the surface particles only (the interior follows by elasticity); false: every particle");
      cs.include_open = c.boolean("include_open", false,
                                  "also the open surface (tissue cut by the image or --open: surface = 2), where a CT "
                                  "registration still sees the motion but a mask's cut face is not a boundary");
      cs.profile = read_profile(c, sc.end_time_s, base_dir);
    } else {
      cs.lr_mm = c.number("lr_mm", 2, Range::non_negative(), "largest LR surface displacement (mm)");
      cs.ap_mm = c.number("ap_mm", 4, Range::non_negative(), "largest AP surface displacement (mm)");
      cs.surface_only = c.boolean("surface_only", true, "limit surface particles only");
    }
    cs.region = read_region(c);
    c.finish();
    sc.constraints.push_back(cs);
  }
  {
    auto o = r.child("output");
    sc.frame_interval_s = o.number("frame_interval_s", std::min(0.05, sc.end_time_s), Range::positive(), "time between frames");
    sc.marker_interval_s = o.number("marker_interval_s", std::min(0.01, sc.end_time_s), Range::positive(), "time between marker samples");
    sc.checkpoint_every_steps = o.integer("checkpoint_every_steps", 0, 0, 1L << 40, "checkpoint period (0: at each frame)");
    o.finish();
  }
  {
    auto s = r.child("stability");
    sc.max_stretch = s.number("max_stretch", 3, Range::open(1, 100), "a neighbour pair stretched beyond this ratio stops the run");
    sc.min_stretch = s.number("min_stretch", 0.2, Range::open(0, 1), "a neighbour pair compressed below this ratio stops the run");
    s.finish();
  }
  r.finish();
  sc.effective = r.effective();
  return sc;
}

SceneConfig read_scene_file(const std::string& path) {
  const auto doc = read_json_file(path);
  return read_scene(doc, path, std::filesystem::path(path).parent_path().string());
}

}  // namespace lungmps::solver
