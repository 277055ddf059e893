// The registry's tables: one line per part. A new part is its own file, a line here and its test.
#include "solver/registry.hpp"

#include "particles/error.hpp"
#include "solver/constraints/constraints.hpp"
#include "solver/growth/growth.hpp"
#include "solver/initial/initial.hpp"
#include "solver/integrators/integrator.hpp"
#include "solver/integrators/integrators.hpp"
#include "solver/loads/loads.hpp"
#include "solver/mps_song.hpp"
#include "solver/tl_corrected.hpp"

namespace lungmps::solver {

namespace {

void read_mps_song(ConfigReader& f, SceneConfig& sc) {
  sc.spin_viscosity =
      f.boolean("spin_viscosity", false,
                "the viscosity also on the particles' spins, relaxed towards their neighbourhood's rotation rate: where spins "
                "are excited and nothing else damps them (one-site ridges at fine spacing)");
}

void read_tl_corrected(ConfigReader& f, SceneConfig& sc) {
  sc.stress_model = f.choice("stress_model", "svk", stress_model_names(), "PK1 stress model");
  sc.hourglass_alpha = f.number("hourglass_alpha", 0.1, Range::closed(0, 10), "Ganzenmueller penalty (0: off)");
  sc.gradient = f.choice("gradient", "linear", {"linear", "quadratic", "quadratic_cell"},
                         "kernel-gradient correction: linear (first-order), quadratic (exact for quadratic fields: no soft surface layer), "
                         "quadratic_cell (also each cell's strain gradient in the energy: beams in bending at few particles across)");
}

std::unique_ptr<Formulation> make_tl_corrected(const SceneConfig& sc) {
  const StressModel sm = sc.stress_model == "linear"        ? StressModel::linear
                         : sc.stress_model == "neo_hookean" ? StressModel::neo_hookean
                                                            : StressModel::svk;
  return std::make_unique<TlCorrected>(sm, sc.hourglass_alpha, sc.gradient == "quadratic", sc.gradient == "quadratic_cell");
}

}  // namespace

const std::vector<FormulationEntry>& formulations() {
  static const std::vector<FormulationEntry> t = {
      {"mps_song",
       "the seeds' MPS solid in the consistent variational form of docs/solver.md 3.3: pair stiffness 4 d mu / n0, P = -lambda eps_vol, "
       "quaternion rotations; `spin_viscosity` the viscosity on the spins too",
       read_mps_song, [](const SceneConfig&) -> std::unique_ptr<Formulation> { return std::make_unique<MpsSong>(); }},
      {"tl_corrected",
       "total-Lagrangian SPH with kernel-gradient correction: `stress_model` linear, svk or neo_hookean; Ganzenmueller hourglass "
       "`hourglass_alpha`; `gradient` linear (first-order, the default), quadratic (exact for quadratic fields: a surface particle reads "
       "its own strain) or quadratic_cell (also each cell integrated with its strain's gradient: beams in bending right at 5 particles "
       "across, 0.27 % from CalculiX on MphElastic's bar)",
       read_tl_corrected, make_tl_corrected},
  };
  return t;
}

const std::vector<IntegratorEntry>& integrators() {
  static const std::vector<IntegratorEntry> t = {symplectic_euler_entry(), velocity_verlet_entry(), rk4_entry(), semi_implicit_entry(),
                                                 relax_entry()};
  return t;
}

const std::vector<LoadEntry>& loads() {
  static const std::vector<LoadEntry> t = {surface_radial_entry(), bottom_pressure_entry(), surface_traction_entry(), body_force_entry(),
                                           target_surface_entry()};
  return t;
}

const std::vector<ConstraintEntry>& constraints() {
  static const std::vector<ConstraintEntry> t = {fixed_entry(),         rib_cage_entry(),          prescribed_displacement_entry(),
                                                 centroid_path_entry(), compression_limit_entry(), mirror_clamp_entry()};
  return t;
}

const std::vector<InitialEntry>& initial_conditions() {
  static const std::vector<InitialEntry> t = {velocity_entry(), rigid_rotation_entry(), bending_mode_entry()};
  return t;
}

const std::vector<GrowthEntry>& growths() {
  static const std::vector<GrowthEntry> t = {isotropic_growth_entry(), aligned_growth_entry()};
  return t;
}

const std::vector<std::string>& stress_model_names() {
  static const std::vector<std::string> v = {"linear", "svk", "neo_hookean"};
  return v;
}

std::string join_names(const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + names[i];
  return s;
}

std::unique_ptr<Formulation> make_formulation(const SceneConfig& sc) {
  const auto* e = find_entry(formulations(), sc.formulation);
  if (!e) throw UsageError("formulation '" + sc.formulation + "' is not known (known: " + join_names(names_of(formulations())) + ")");
  return e->make(sc);
}

std::unique_ptr<Integrator> make_integrator(const SceneConfig& sc) {
  const auto* e = find_entry(integrators(), sc.integrator);
  if (!e) throw UsageError("integrator '" + sc.integrator + "' is not known (known: " + join_names(names_of(integrators())) + ")");
  return e->make(sc);
}

std::string parts_table() {
  std::string s = "| kind | name | what it is |\n|---|---|---|\n";
  auto rows = [&](const char* kind, const auto& table) {
    for (const auto& e : table) s += std::string("| ") + kind + " | `" + e.name + "` | " + e.summary + " |\n";
  };
  rows("formulation", formulations());
  rows("integrator", integrators());
  rows("load", loads());
  rows("constraint", constraints());
  rows("initial", initial_conditions());
  rows("growth", growths());
  return s;
}

}  // namespace lungmps::solver
