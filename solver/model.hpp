#pragma once
// The discrete model the solver integrates, in SI units, in the total-Lagrangian form: reference
// positions, neighbour lists and every per-pair constant are built once and never rebuilt.
// Structure of arrays throughout; the neighbour lists are compressed rows (particles/neighbours).
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "particles/neighbours.hpp"
#include "particles/particle_set.hpp"
#include "solver/material.hpp"
#include "solver/scene.hpp"

namespace lungmps::solver {

struct Model {
  std::size_t n = 0;
  double dl = 0;                     // lattice spacing (m)
  double support = 0;                // neighbour radius (m)
  std::vector<double> X, Y, Z;       // reference positions (m)
  std::vector<double> volume, mass;  // m^3, kg
  std::vector<std::uint16_t> mat;    // index into materials
  std::vector<Material> materials;
  // Each material's constants for the inner loops, looked up through mat (2 bytes per particle,
  // not 32: the table stays in cache).
  struct Constants {
    double lam = 0, mu = 0, eta = 0;  // Pa, Pa, Pa s
  };
  std::vector<Constants> constants;  // parallel to materials
  double lam_of(std::size_t i) const { return constants[mat[i]].lam; }
  double mu_of(std::size_t i) const { return constants[mat[i]].mu; }
  double eta_of(std::size_t i) const { return constants[mat[i]].eta; }
  double inertia_of(std::size_t i) const { return mass[i] * dl * dl / 6; }  // I = m dl^2 / 6 (kg m^2)
  // The largest P-wave speed sqrt((lambda + 2 mu) / rho) of the materials some particle is made of
  // (a scene's material that no particle carries sets no time step), and of those their largest
  // shear speed.
  double max_c_p() const;
  double max_c_s() const;
  // The reference pairs within `support`, each once: upper rows (j > i) of the neighbour list, 4
  // bytes per pair; every pair loop updates both ends (PairLoop; a row sum such as a moment
  // matrix adds each pair's term to both particles). Per-pair constants (r0 = X_j - X_i, |r0|, weights,
  // kernel gradients) are recomputed from the reference positions in the loops rather than
  // stored: the recomputation is cheaper than the memory traffic it saves (solver.md 8.3).
  NeighbourList pairs;
  std::size_t pairs_between_lungs_dropped = 0;  // label 1 - label 2 pairs left out (separate bodies)
  double n0 = 0, lambda0 = 0;                   // MPS reference number density and Laplacian lambda
  std::vector<double> number_density;           // n_i = sum_j w0(|r0_ij|) per particle (n0 is the largest)
  // Particles whose motion is prescribed component-wise (bit 0 x, 1 y, 2 z).
  std::vector<std::uint8_t> fixed_mask;
  // Ghost particles (mirror_clamp with tl_corrected): positions set from their images, no strain
  // energy of their own (tl_corrected's stress left out), their internal force handed to the image.
  // Empty when there are none.
  std::vector<std::uint8_t> stress_free;
  // Growth (the scene's "growth", growth/*.cpp): particle i's stress-free shape stretched by U_i(t)
  // = I + f(t) D_i, f the growth's profile and D_i = U_i - I its final symmetric stretch less the
  // identity, and the pair (i, j)'s reference vector by U_ij = I + f (D_i + D_j) / 2 wherever a
  // strain is measured (the formulation, the stability watch, the pulls' relief, compression_limit);
  // the weights stay those of the reference distances. A shape change the growth describes carries
  // no stress. Empty: none (no term evaluated).
  struct Growth {
    std::vector<std::uint16_t> index;      // per particle: its tensor in D (0: none)
    std::vector<std::array<double, 6>> D;  // U - I (xx, yy, zz, xy, xz, yz); D[0] = 0
    Profile profile;
    bool on() const { return !index.empty(); }
    // v = (D_i + D_j) / 2 r0: d(U_ij r0) / df.
    void rate(std::size_t i, std::size_t j, const double* r0, double* v) const {
      const auto& a = D[index[i]];
      const auto& b = D[index[j]];
      double d[6];
      for (int k = 0; k < 6; ++k) d[k] = index[i] == index[j] ? a[std::size_t(k)] : 0.5 * (a[std::size_t(k)] + b[std::size_t(k)]);
      v[0] = d[0] * r0[0] + d[3] * r0[1] + d[4] * r0[2];
      v[1] = d[3] * r0[0] + d[1] * r0[1] + d[5] * r0[2];
      v[2] = d[4] * r0[0] + d[5] * r0[1] + d[2] * r0[2];
    }
  };
  Growth growth;
  // |U_ij r0| / |r0| at time t (1 without growth): a pair's grown reference length over its reference length.
  double pair_growth(std::size_t i, std::size_t j, double t) const {
    if (!growth.on()) return 1.0;
    const double r0[3] = {X[j] - X[i], Y[j] - Y[i], Z[j] - Z[i]};
    double v[3];
    growth.rate(i, j, r0, v);
    const double f = growth.profile.factor(t);
    const double a[3] = {r0[0] + f * v[0], r0[1] + f * v[1], r0[2] + f * v[2]};
    return std::sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / (r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2]));
  }
};

// The constants of each material.
std::vector<Model::Constants> material_constants(const std::vector<Material>& materials);

// Builds the model from a particle set (mm on disk -> SI here, through units::mm_to_si).
// `support_dl` is the neighbour radius in lattice spacings; `material_of_label[l]` indexes materials.
// `material_of_particle` (optional, one per particle) overrides it per particle (tissue from the CT).
Model build_model(const ParticleSet& ps, double support_dl, const std::vector<Material>& materials,
                  const std::vector<int>& material_of_label, const std::vector<int>* material_of_particle = nullptr);

// MPS weight w(r) = re / r - 1 (r <= re), evaluated at reference distances (solver.md 1.3 item 7).
inline double mps_weight(double r, double re) { return r > 0 && r <= re ? re / r - 1 : 0; }
// The same weight when 1/r is at hand (the per-pair kernels need 1/|r0| anyway): no division.
inline double mps_weight_inv(double r, double inv_r, double re) { return r > 0 && r <= re ? re * inv_r - 1 : 0; }

}  // namespace lungmps::solver
