#pragma once
// Particle sets and scenes for the solver tests, made in code (mm on disk, like voxelize makes).
#include <Eigen/Dense>
#include <cmath>
#include <nlohmann/json.hpp>

#include "particles/particle_set.hpp"
#include "solver/scene.hpp"
#include "solver/model.hpp"
#include "solver/state.hpp"

namespace lungmps::test {

// A block of nx x ny x nz particles at cell centres, spacing dl_mm, corner at the origin.
inline ParticleSet block(int nx, int ny, int nz, double dl_mm, std::uint8_t label = 1) { return lattice_block(nx, ny, nz, dl_mm, label); }

// Lattice points within radius R (in spacings) of the origin; surface = a 6-neighbour missing.
inline ParticleSet sphere(double R_dl, double dl_mm, std::uint8_t label = 1) { return lattice_sphere(R_dl, dl_mm, label); }

inline nlohmann::json material(double E, double nu, double rho, double kappa = 0, std::vector<int> labels = {1}) {
  return {{"labels", labels}, {"youngs_modulus_pa", E}, {"poisson_ratio", nu}, {"density_kg_m3", rho}, {"viscosity_m2_s", kappa}};
}

inline solver::SceneConfig scene(const nlohmann::json& j) { return solver::read_scene(j, "test-scene", "."); }

// Positions x_i = A X_i (a linear map of the reference configuration; rotations untouched).
inline void map_positions(solver::State& s, const solver::Model& m, const Eigen::Matrix3d& A) {
  for (std::size_t i = 0; i < m.n; ++i) {
    const Eigen::Vector3d x = A * Eigen::Vector3d(m.X[i], m.Y[i], m.Z[i]);
    s.x[i] = x[0];
    s.y[i] = x[1];
    s.z[i] = x[2];
  }
}

// f(x, y, z) (mm) sampled on a cubic grid of n^3 voxels of `spacing` mm from `origin` mm (each axis).
template <typename F>
Volume<float> sampled_field(std::size_t n, double spacing, double origin, F f) {
  ImageGrid g;
  g.size = {n, n, n};
  g.spacing = {spacing, spacing, spacing};
  g.origin = {origin, origin, origin};
  Volume<float> v(g);
  for (std::size_t k = 0; k < n; ++k)
    for (std::size_t j = 0; j < n; ++j)
      for (std::size_t i = 0; i < n; ++i) {
        const auto p = g.to_physical(double(i), double(j), double(k));
        v.at(i, j, k) = float(f(p[0], p[1], p[2]));
      }
  return v;
}

}  // namespace lungmps::test
