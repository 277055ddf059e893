#pragma once
// Formulation "tl_corrected": total-Lagrangian SPH with kernel-gradient correction (O'Connor &
// Rogers 2021; SPHinXsys/TrixiParticles form; solver-spec.md section 4.1). Wendland C2 kernel,
// h = 1.3 dl, support 2h; all kernel quantities at reference positions.
//
//   gradW_ab = W'(|X_ab|) X_ab / |X_ab|,   X_ab = X_a - X_b
//   L_a      = ( -sum_b V_b gradW_ab (x) X_ab )^-1             (correction matrix, built once)
//   F_a      = -( sum_b V_b x_ab (x) gradW_ab ) L_a^T           (deformation gradient)
//   P_a      = first Piola-Kirchhoff stress of F_a (model: linear | svk | neo_hookean)
//   f_a      = V_a sum_b V_b (P_a L_a + P_b L_b) gradW_ab        (= -dU/dx_a, U = sum_a V_a psi(F_a))
//   hourglass (Ganzenmueller 2015, spec 4.2), on when alpha > 0:
//   delta_ab = ((F_a + F_b) X_ab - 2 x_ab) . x_ab/|x_ab|
//   f_a     += 1/2 alpha sum_b V_a V_b W_ab / |X_ab|^2 E_ab delta_ab x_ab/|x_ab|
// Stress models: svk  S = lambda tr(E) I + 2 mu E, E = (F^T F - I)/2, P = F S (objective);
//                neo_hookean  S = mu (I - C^-1) + lambda ln(J) C^-1, P = F S (objective);
//                linear  P = lambda tr(e) I + 2 mu e, e = (F + F^T)/2 - I (small strain; NOT
//                objective under large rotations, kept for comparison with linear theory).
#include <string>
#include <vector>

#include "solver/formulation.hpp"
#include "solver/pair_loop.hpp"

namespace lungmps::solver {

enum class StressModel { linear, svk, neo_hookean };

class TlCorrected : public Formulation {
 public:
  TlCorrected(StressModel sm, double hourglass_alpha) : model_(sm), alpha_(hourglass_alpha) {}
  std::string name() const override { return "tl_corrected"; }
  double support_dl() const override { return 2.6; }
  void setup(const Model& m) override;
  void forces(const State& s, Forces& f) override;
  double strain_energy(const State& s) override;
  void stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) override;
  double omega_max(const Model& m) const override;  // 0.897 c_p / dl (spec 5.1)

 private:
  void deformation(const State& s);
  template <bool Hourglass>
  void force_pass(const State& s, Forces& f);
  const Model* m_ = nullptr;
  PairLoop pairs_;  // each pair once, both ends updated
  StressModel model_;
  double alpha_;
  double h_ = 0;
  std::vector<double> L_;   // 9 per particle
  std::vector<double> F_;   // 9 per particle
  std::vector<double> PL_;  // 9 per particle: P_a L_a
  std::vector<double> psi_; // energy density per particle
  std::vector<double> E_;   // Young's modulus per particle (hourglass)
};

// Wendland C2 kernel in 3-D and its derivative, support 2h.
inline double wendland_c2(double r, double h) {
  const double q = r / h;
  if (q >= 2) return 0;
  const double a = 21.0 / (16.0 * 3.14159265358979323846 * h * h * h);
  const double t = 1 - 0.5 * q;
  return a * t * t * t * t * (2 * q + 1);
}
inline double wendland_c2_dr(double r, double h) {
  const double q = r / h;
  if (q >= 2) return 0;
  const double a = 21.0 / (16.0 * 3.14159265358979323846 * h * h * h);
  const double t = 1 - 0.5 * q;
  return a * (-5 * q) * t * t * t / h;
}

}  // namespace lungmps::solver
