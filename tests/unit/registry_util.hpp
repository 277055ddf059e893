#pragma once
// What the registry tests share: a base scene, a load and a constraint by name, a sphere's distance field.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "solver/simulation.hpp"
#include "solver_fixtures.hpp"

namespace lungmps::regtest {

using nlohmann::json;

inline json base(double end_s = 0.05) {
  return {{"schema_version", 1}, {"time", {{"end_s", end_s}}}, {"materials", {{"lung", test::material(780, 0.3, 960)}}}};
}

// The minimal keys of each load and constraint.
inline json load_of(const std::string& type) {
  if (type == "surface_radial") return {{"type", type}, {"traction_pa", 10}};
  if (type == "bottom_pressure") return {{"type", type}, {"pressure_pa", 10}};
  if (type == "surface_traction") return {{"type", type}, {"traction_pa", 10}, {"direction", {1, 0, 0}}};
  if (type == "body_force") return {{"type", type}, {"acceleration_m_s2", {0, 0, -9.81}}};
  if (type == "target_surface") return {{"type", type}, {"stiffness_pa_per_mm", 100}};
  return {{"type", type}};
}
inline json constraint_of(const std::string& type) {
  if (type == "fixed") return {{"type", type}, {"components", "z"}};
  if (type == "mirror_clamp") return {{"type", type}, {"point_mm", {0, 0, -7.5}}, {"normal", {0, 0, 1}}};  // on a cell face
  return {{"type", type}};
}

// A sphere of radius r (mm) as a signed distance on a 2 mm grid over [-40, 40] mm^3.
inline Volume<float> sphere_sdf(double r) {
  return test::sampled_field(41, 2.0, -40.0, [r](double x, double y, double z) { return std::sqrt(x * x + y * y + z * z) - r; });
}

}  // namespace lungmps::regtest
