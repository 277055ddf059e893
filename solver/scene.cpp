#include "solver/scene.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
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

double Profile::max_factor() const {
  if (kind != Kind::csv || table.empty()) return 1;
  double m = 0;
  for (const auto& [t, f] : table) m = std::max(m, std::fabs(f));
  return m;
}

namespace {

// The registry entry a part's "type" names; else the error lists the known names.
template <class Entry>
const Entry& known_type(ConfigReader& r, const std::vector<Entry>& table, const std::string& what) {
  const std::string names = join_names(names_of(table));
  if (!r.has("type")) r.fail("type", "is required (" + what + ": one of " + names + ")");
  const std::string t = r.text("type", "");
  const Entry* e = find_entry(table, t);
  if (!e) r.fail("type", "= \"" + t + "\" is not a known " + what + " (known: " + names + ")");
  return *e;
}

// Each element of the array `key`: its entry by "type" reads its own keys, then the region every
// part has (and `common`'s keys: a load's profile); an unknown key is refused.
template <class T>
struct Same {  // keeps Spec out of the deduction from `common`
  using type = T;
};
template <class Entry, class Spec>
void read_parts(ConfigReader& r, const char* key, const std::vector<Entry>& table, const char* what, const SceneReadContext& ctx,
                std::vector<std::shared_ptr<const Spec>>& out,
                const std::function<void(ConfigReader&, typename Same<Spec>::type&)>& common = {}) {
  for (auto& c : r.children(key)) {
    const auto& e = known_type(c, table, what);
    auto part = e.read(c, ctx);
    part->type = e.name;
    part->region = read_region(c);
    if (common) common(c, *part);
    c.finish();
    out.push_back(std::move(part));
  }
}

}  // namespace

std::array<double, 3> required_vector3(ConfigReader& r, const std::string& key, const std::string& help) {
  const auto v = r.numbers(key, {}, 3, Range::any(), help);
  if (v.size() != 3) r.fail(key, "is required (3 numbers)");
  return {v[0], v[1], v[2]};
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
  g.bottom_mm =
      r.number("bottom_mm", 0, Range::non_negative(), "only particles within this of their label's most inferior particle (0: off)");
  g.top_fraction = r.number("top_fraction", 0, Range::closed(0, 1),
                            "only particles within this fraction of their label's superior extent of its most superior particle (0: off)");
  g.bottom_fraction =
      r.number("bottom_fraction", 0, Range::closed(0, 1),
               "only particles within this fraction of their label's superior extent of its most inferior particle (0: off)");
  return g;
}

Profile read_profile(ConfigReader& r, double end_s, const std::string& base_dir) {
  Profile p;
  p.kind =
      Profile::kind_of(r.choice("profile", "smoothstep", {"constant", "linear", "smoothstep", "csv"}, "time profile of the load factor"));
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
      if (!std::isfinite(t) || !std::isfinite(v))
        r.fail("profile_csv", ": " + path + ":" + std::to_string(ln) + " holds a non-finite number");
      if (!p.table.empty() && t <= p.table.back().first)
        r.fail("profile_csv", ": " + path + ":" + std::to_string(ln) + ": times must increase");
      p.table.push_back({t, v});
    }
    if (p.table.empty()) r.fail("profile_csv", ": " + path + " has no rows");
  }
  return p;
}

SceneConfig read_scene(const nlohmann::json& doc, const std::string& source, const std::string& base_dir) {
  SceneConfig sc;
  ConfigReader r(doc, source);
  if (!r.has("schema_version")) r.fail("schema_version", "is required (1)");
  sc.schema_version = int(r.integer("schema_version", 1, 1, 1, "scene file format version"));
  sc.description = r.text("description", "", "free text: where the scene comes from");

  {
    auto f = r.child("formulation");
    const auto& e = f.has("type") ? known_type(f, formulations(), "formulation") : *find_entry(formulations(), f.text("type", "mps_song"));
    sc.formulation = e.name;
    e.read(f, sc);
    f.finish();
  }
  {
    auto t = r.child("time", true);
    sc.end_time_s = t.required_number("end_s", Range::positive(), "simulated time (s)");
    t.finish();
  }
  {
    auto g = r.child("integrator");
    const auto& e =
        g.has("type") ? known_type(g, integrators(), "integrator") : *find_entry(integrators(), g.text("type", "semi_implicit"));
    sc.integrator = e.name;
    sc.safety = g.number("safety", 0.5, Range::open(0, 1), "fraction of the stability limit used for dt");
    sc.dt_s = g.number("dt_s", 0, Range::non_negative(), "time step (0: automatic from the stability limits)");
    e.read(g, sc);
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
        if (std::find(seen.begin(), seen.end(), l) != seen.end())
          m.fail("labels", "gives label " + std::to_string(l) + " a second material");
        seen.push_back(l);
      }
      mt.youngs_modulus_pa = m.required_number("youngs_modulus_pa", Range::positive(), "Young's modulus E (Pa)");
      mt.poisson_ratio =
          m.required_number("poisson_ratio", Range::open(-1, 0.5), "Poisson's ratio (0.5 or more: incompressible, not allowed)");
      mt.density_kg_m3 = m.required_number("density_kg_m3", Range::positive(), "density (kg/m^3)");
      mt.viscosity_m2_s =
          m.number("viscosity_m2_s", 0, Range::non_negative(), "kinematic Kelvin-Voigt viscosity kappa (m^2/s); eta = rho kappa");
      mt.ct_stiffness_exponent =
          m.number("ct_stiffness_exponent", 0, Range::closed(0, 4),
                   "tissue from the CT (0: off; needs particles voxelized with --ct): E_i = E (f_i / f_ref)^p and rho_i = 1000 f_i "
                   "kg/m^3 (density_kg_m3 unused), f = (HU + 1000) / 1000 the tissue fraction (clamped to [0.02, 1.2]), f_ref "
                   "the median over the material's particles; 2 is the foam law E ~ rho^2 (Gibson & Ashby)");
      mt.ct_stiffness_optional = m.choice("ct_stiffness_without_ct", "refuse", {"refuse", "uniform"},
                                          "particles without HU (voxelized without --ct): refuse the run, or keep the "
                                          "material uniform") == "uniform";
      m.finish();
      sc.materials.push_back(mt);
      sc.material_labels.push_back(labels);
    }
    ms.finish();
  }
  const SceneReadContext ctx{sc, base_dir};
  read_parts(r, "loads", loads(), "load", ctx, sc.loads,
             [&](ConfigReader& l, LoadSpec& ld) { ld.profile = read_profile(l, sc.end_time_s, base_dir); });
  read_parts(r, "constraints", constraints(), "constraint", ctx, sc.constraints);
  read_parts(r, "initial", initial_conditions(), "initial condition", ctx, sc.initial);
  read_parts(r, "growth", growths(), "growth", ctx, sc.growth);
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
