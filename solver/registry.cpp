#include "solver/registry.hpp"

#include "particles/error.hpp"
#include "solver/mps_song.hpp"
#include "solver/scene.hpp"
#include "solver/tl_corrected.hpp"

namespace lungmps::solver {

const std::vector<std::string>& formulation_names() {
  static const std::vector<std::string> v = {"mps_song", "tl_corrected"};
  return v;
}
const std::vector<std::string>& integrator_names() {
  static const std::vector<std::string> v = {"symplectic_euler", "velocity_verlet", "rk4", "semi_implicit", "relax"};
  return v;
}
const std::vector<std::string>& load_names() {
  static const std::vector<std::string> v = {"surface_radial", "bottom_pressure", "surface_traction", "body_force", "target_surface"};
  return v;
}
const std::vector<std::string>& constraint_names() {
  static const std::vector<std::string> v = {"fixed", "rib_cage", "prescribed_displacement"};
  return v;
}
const std::vector<std::string>& stress_model_names() {
  static const std::vector<std::string> v = {"linear", "svk", "neo_hookean"};
  return v;
}

std::unique_ptr<Formulation> make_formulation(const SceneConfig& sc) {
  if (sc.formulation == "mps_song") return std::make_unique<MpsSong>();
  if (sc.formulation == "tl_corrected") {
    StressModel sm = sc.stress_model == "linear" ? StressModel::linear
                     : sc.stress_model == "neo_hookean" ? StressModel::neo_hookean
                                                        : StressModel::svk;
    return std::make_unique<TlCorrected>(sm, sc.hourglass_alpha, sc.gradient == "quadratic", sc.gradient == "quadratic_cell");
  }
  throw UsageError("formulation '" + sc.formulation + "' is not known (known: mps_song, tl_corrected)");
}

}  // namespace lungmps::solver
