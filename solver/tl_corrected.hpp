#pragma once
// Formulation "tl_corrected": total-Lagrangian SPH with kernel-gradient correction (O'Connor &
// Rogers 2021; SPHinXsys/TrixiParticles form; docs/solver.md 4.1). Wendland C2 kernel,
// h = 1.3 dl, support 2h; all kernel quantities at reference positions.
//
//   gradW_ab = W'(|X_ab|) X_ab / |X_ab|,   X_ab = X_a - X_b
//   L_a      = ( -sum_b V_b gradW_ab (x) X_ab )^-1             (correction matrix, built once)
//   F_a      = -( sum_b V_b x_ab (x) gradW_ab ) L_a^T           (deformation gradient)
//   P_a      = first Piola-Kirchhoff stress of F_a (model: linear | svk | neo_hookean)
//   f_a      = V_a sum_b V_b (P_a L_a + P_b L_b) gradW_ab        (= -dU/dx_a, U = sum_a V_a psi(F_a))
//   hourglass (Ganzenmueller 2015, solver.md 4.2), on when alpha > 0:
//   delta_ab = ((F_a + F_b) X_ab - 2 x_ab) . x_ab/|x_ab|
//   f_a     += 1/2 alpha sum_b V_a V_b W_ab / |X_ab|^2 E_ab delta_ab x_ab/|x_ab|
// gradient "quadratic": the gradient weights exact for quadratic fields, so that a
// surface particle (a one-sided neighbourhood) reads its own strain, not the strain of its
// neighbourhood's centroid, which lies about a spacing deeper (the soft surface layer):
//   s_ab = (X_b - X_a)/h, p(s) = [s_x s_y s_z s_x^2 s_y^2 s_z^2 s_x s_y s_y s_z s_z s_x],
//   M_a  = sum_b V_b W_ab p(s_ab) p(s_ab)^T  (9 x 9, built once; inverted on its eigenvalues above
//          1e-3 of the largest, below a lattice corner's 8.9e-3; a particle whose fit is worse keeps
//          the first-order weights: never a blind inverse)
//   G_ab = (1/h) [M_a^+ V_b W_ab p(s_ab)]_(0..2),   F_a = sum_b (x_b - x_a) (x) G_ab
//   f_a += V_a P_a G_ab - V_b P_b G_ba per pair (= -dU/dx_a; both ends, opposite signs)
// ("linear", the default: G_ab = V_b L_a gradW_ab, the same F and f as above.)
// gradient "quadratic_cell": also each particle's cell (a cube of volume V_a) integrated with the
// strain's own gradient, not at its centre only: nodal integration of a linearly varying strain
// misses the cell's second moment, so the bending stiffness of a beam N particles thick comes out
// (1 - 1/N^2) times too small (4 % at 5 across). With the Hessian weights of the same fit,
//   dF_k = sum_b (x_b - x_a) (x) H_ab(:, k),   dE_k = sym(F^T dF_k),   S_k = lambda tr(dE_k) I + 2 mu dE_k
//   psi_a += c sum_k dE_k : S_k / 2,   c = V_a^(2/3) / 12   (the cube's <(X - X_a)_k^2>)
// objective (Green strain), zero for a uniform strain, positive otherwise.
// Stress models: svk  S = lambda tr(E) I + 2 mu E, E = (F^T F - I)/2, P = F S (objective);
//                neo_hookean  S = mu (I - C^-1) + lambda ln(J) C^-1, P = F S (objective);
//                linear  P = lambda tr(e) I + 2 mu e, e = (F + F^T)/2 - I (small strain; NOT
//                objective under large rotations, kept for comparison with linear theory).
#include <cstdint>
#include <string>
#include <vector>

#include "solver/formulation.hpp"
#include "solver/pair_loop.hpp"

namespace lungmps::solver {

enum class StressModel { linear, svk, neo_hookean };

class TlCorrected : public Formulation {
 public:
  // quadratic: the gradient weights exact for quadratic fields; cell: also each particle cell's own
  // strain gradient in the energy (gradient "quadratic_cell").
  TlCorrected(StressModel sm, double hourglass_alpha, bool quadratic = false, bool cell = false)
      : model_(sm), alpha_(hourglass_alpha), quadratic_(quadratic || cell), cell_(cell) {}
  std::string name() const override { return "tl_corrected"; }
  double support_dl() const override { return 2.6; }
  void setup(const Model& m) override;
  void forces(const State& s, Forces& f) override;
  double strain_energy(const State& s) override;
  void stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) override;
  double omega_max(const Model& m) const override;  // 0.897 c_p / dl (solver.md 5.1)

 private:
  void deformation(const State& s);
  void force_pass(const State& s, Forces& f);
  void gather_weights(const State& s);

 public:
  // The arrays the row kernels (tl_corrected.cpp) read and write.
  struct RowsView {
    const std::uint32_t* index;
    const double *X, *Y, *Z, *x, *y, *z;
    const double *wab, *wba, *T, *F, *hg, *V, *E;
    double h, alpha;
    double *D, *fx, *fy, *fz;
  };

 private:
  RowsView rows(const State& s, Forces* f);
  void quadratic_weights();
  const Model* m_ = nullptr;
  PairLoop pairs_;  // each pair once, both ends updated
  StressModel model_;
  double alpha_;
  bool quadratic_ = false, cell_ = false;
  // K weights per upper pair and end (quadratic), w = (G_x G_y G_z) and with the cell the Hessian
  // weights (xx yy zz xy yz zx) of that end (K = 3 or 9); per particle
  // D_ = sum_b (x_b - x_a) (x) w_ab and T_ = V [P | the cell's Q_k columns] (3 x KP_ each, row-major,
  // zero beyond K).
  int KP_ = 4;  // K padded to whole 4-double vectors (4 or 12), the stride of w, D and T rows
  std::vector<double> Wab_, Wba_, D_, T_;
  std::vector<double> cell_c_;  // cell: V_a^(2/3) / 12 per particle
  double h_ = 0;
  std::size_t first_order_ = 0;  // quadratic: particles left on the first-order weights
  std::vector<double> L_;        // 9 per particle
  // The projector on the directions L leaves out, 9 per particle that has one, at slot null_of_[a]
  // (-1: none); F_a is completed by it.
  std::vector<double> null_;
  std::vector<std::int32_t> null_of_;
  static constexpr double kWeak = 0.05;  // of the largest eigenvalue of M_a: left out below
  static constexpr double kFloor = 0.2;  // absolute (M = I in a full neighbourhood): inverted as this below
  std::vector<double> F_;                // 9 per particle
  std::vector<double> PL_;               // 9 per particle: P_a
  std::vector<double> psi_;              // energy density per particle
  std::vector<double> E_;                // Young's modulus per particle (hourglass)
  std::vector<double> hg_;               // quadratic, hourglass: 1/2 alpha V_a V_b W_ab / |X_ab|^2 E_ab per upper pair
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
