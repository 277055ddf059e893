#pragma once
// The one explicit list of names the scene may use. An unknown name fails and lists these.
#include <memory>
#include <string>
#include <vector>

#include "solver/formulation.hpp"

namespace lungmps::solver {

struct SceneConfig;

const std::vector<std::string>& formulation_names();   // mps_song, tl_corrected
const std::vector<std::string>& integrator_names();    // symplectic_euler, velocity_verlet, rk4, semi_implicit, relax
const std::vector<std::string>& load_names();          // surface_radial, bottom_pressure, surface_traction, body_force, target_surface
const std::vector<std::string>& constraint_names();    // fixed, rib_cage, prescribed_displacement
const std::vector<std::string>& stress_model_names();  // linear, svk, neo_hookean

std::unique_ptr<Formulation> make_formulation(const SceneConfig& sc);

}  // namespace lungmps::solver
