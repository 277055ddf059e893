#pragma once
// Formulation "mps_song": the seeds' elastic MPS solid (Song, Koshizuka & Oka), in the consistent
// variational total-Lagrangian form of docs/solver.md 3.3. Reference pairs within
// re = 2.1 dl, weights w0 = re/|r0| - 1 at reference distances, d = 3.
//
//   r_ij   = x_j - x_i,   r0_ij = X_j - X_i
//   qbar   = normalize(q_i + s q_j), s = sign(q_i . q_j);   R_ij = R(qbar)
//   u_ij   = r_ij - R_ij r0_ij                                (rotation-free pair displacement)
//   eps_i  = (d/n0) sum_j w0 (|r_ij| - |r0_ij|) / |r0_ij|      (volumetric strain)
//   P_i    = -lambda_i eps_i
//   k_ij   = V_ij (4 d mu_ij / n0) w0 / |r0_ij|^2              (pair shear stiffness; 4, not 2: solver.md 3.3)
//   f_i    = sum_j [ k_ij u_ij  -  (d/n0) (V_i P_i + V_j P_j) w0 e_ij / |r0_ij| ]
//   T_i    = 1/2 sum_j (R_ij r0_ij) x (k_ij u_ij)
//   U      = sum_i V_i lambda_i eps_i^2 / 2  +  sum_pairs k_ij |u_ij|^2 / 2
// mu_ij is the harmonic mean of the two particles' shear moduli, V_ij the mean volume.
// Where this differs from the seeds' printed equations (2 d mu / n0, P_hat = min P_j, current
// distances in w) the seeds are wrong: solver.md 1.3 items 3, 6, 7.
#include <string>
#include <vector>

#include "solver/formulation.hpp"
#include "solver/pair_loop.hpp"

namespace lungmps::solver {

// Which build of the SIMD pair kernels (mps_song's, tl_corrected's) runs: "auto" (the default: the widest this CPU runs),
// "avx512", "avx2" (with FMA) or "base" (any x86-64). Throws UsageError for an unknown name or one
// this CPU cannot run. pair_kernel_isa() names the build in use.
void set_pair_kernel_isa(const std::string& name);
std::string pair_kernel_isa();
// The same choice for the other formulations' row kernels (tl_corrected): 0 base, 1 avx2, 2 avx512.
int pair_kernel_isa_level();

class MpsSong : public Formulation {
 public:
  std::string name() const override { return "mps_song"; }
  bool has_rotation() const override { return true; }
  double support_dl() const override { return 2.1; }
  void setup(const Model& m) override;
  void forces(const State& s, Forces& f) override;
  double strain_energy(const State& s) override;
  void stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) override;
  // max(sqrt(24) c_s, 1.05 c_p) / dl: the particle-rotation branch or the volumetric branch
  // (solver.md 3.5; 1.333 c_p/dl at nu = 0.46), for the stiffest material present.
  double omega_max(const Model& m) const override;
  double growth_dudf() const override { return growth_dudf_; }

 private:
  void volumetric_strain(const State& s);
  const Model* m_ = nullptr;
  std::vector<double> eps_;   // volumetric strain per particle
  std::vector<double> dudf_;  // growth: dU/df of each particle's upper pairs at the last forces()
  double growth_dudf_ = 0;
  PairLoop pairs_;  // the force and strain loops, once per pair, a row at a time
};

}  // namespace lungmps::solver
