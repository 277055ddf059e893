#pragma once
// Kelvin-Voigt viscosity eta Laplacian(v), eta = rho kappa (solver.md 1.3 item 1), with the MPS
// Laplacian on the reference neighbours (constant in the total-Lagrangian form):
//   f^v_i = sum_j (2 d * 2 / (S_i + S_j)) eta_ij V_ij w0_ij (v_j - v_i),   S_i = sum_j w0_ij |r0_ij|^2
// (S_i = lambda0 n0 inside; the pair mean of S keeps the operator consistent at a surface, where
// the plain lambda0 n0 under-counts, and the matrix symmetric). eta_ij and V_ij are pair means. Explicitly it is one more neighbour pass;
// implicitly (integrator semi_implicit) it is the constant symmetric matrix C of the same sum, and each step solves (M - dt C) v_new = M v*
// for the three components at once (Jacobi-preconditioned CG).
#include <memory>
#include <vector>

#include "solver/model.hpp"
#include "solver/pair_loop.hpp"
#include "solver/state.hpp"

namespace lungmps::solver {

class Viscosity {
 public:
  explicit Viscosity(const Model& m);
  // Adds f^v to f; returns the dissipated power sum_i f^v_i . v_i (<= 0).
  double add_forces(const State& s, Forces& f) const;
  // Spectral radius of the kinematic operator (1/m_i) C (1/s per unit dt), for the explicit limit.
  double max_rate() const { return max_rate_; }
  // Backward-Euler velocity update v <- (M - dt C)^-1 M v for the free components.
  // The CG stops at ||r|| <= tolerance ||M v*|| per component.
  void implicit_update(State& s, double dt, double tolerance);
  double last_dissipation() const { return last_dissipation_; }
  // The particles' spins (formulations with rotation) relaxed, backward-Euler, towards the rigid
  // rotation rate of their neighbourhood, w_i <- (w_i + dt g_i wbar_i) / (1 + dt g_i), with
  //   wbar_i = (tr M_i I - M_i)^-1 sum_j w0_ij r_ij x v_ij,   M_i = sum_j w0_ij r_ij r_ij^T
  //            (the rate of the neighbourhood's best rigid rotation: exact for a rigid rotation)
  //   g_i    = sum_j c_ij |r0_ij|^2 / (m_i dl^2)
  // g_i is the rate at which the same pair coefficients c_ij damp a spin mismatch d: the pair's contact
  // velocity d x r/2 under the viscous force c, its torque (r/2) x (c d x r/2), summed over an isotropic
  // neighbourhood and divided by the inertia m dl^2 / 6. Without it a spin has no viscosity at all:
  // the Kelvin-Voigt term acts on velocity differences only, and the spins of particles whose pairs
  // are compressed (one-site ridges at fine spacing) grew without bound once the load stopped
  // (Learn2Reg at 2 mm: the spins' energy doubled every 0.1 s after the ramp, docs/study.md).
  // Returns the kinetic energy of the spins it removed (J).
  double relax_spins(State& s, double dt);
  int last_iterations() const { return last_iterations_; }  // CG iterations of the last implicit update
  long total_iterations() const { return total_iterations_; }
  long updates() const { return updates_; }
  // The last two updates' velocity changes (3 per particle, interleaved): the next solve starts
  // from v* + 2 dv_last - dv_before (linear extrapolation; v* + dv_last after one update). Part of
  // a checkpoint so that a resumed run repeats the same iterations.
  const std::vector<double>& warm_start() const { return prev_dv_; }
  const std::vector<double>& warm_start_before() const { return prev2_dv_; }
  void set_warm_start(std::vector<double> last, std::vector<double> before) {
    prev_dv_ = std::move(last);
    prev2_dv_ = std::move(before);
  }

 private:
  double coefficient(std::size_t i, std::size_t j) const;
  const Model& m_;
  PairLoop pairs_;                 // each pair once (the explicit force and the implicit matrix product)
  std::vector<double> moment_;     // S_i
  std::vector<double> spin_rate_;  // g_i (1/s)
  std::vector<double> spin_sums_;  // the rotation rate's sums, 9 per particle (scratch)
  double max_rate_ = 0;
  double last_dissipation_ = 0;
  int last_iterations_ = 0;
  long total_iterations_ = 0, updates_ = 0;
  std::vector<double> prev_dv_, prev2_dv_;  // the last and the one before
  struct Solver;
  std::shared_ptr<Solver> solver_;
  double solver_dt_ = -1;
};

}  // namespace lungmps::solver
