#pragma once
// The per-particle 3x3 algebra of the corrected total-Lagrangian formulation (solver/tl_corrected*.cpp
// only): tensors stored row-major by particle, F completed on the directions the correction leaves
// out, the hourglass constant and the first Piola-Kirchhoff stress of each stress model.
#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <vector>

#include "solver/tl_corrected.hpp"

namespace lungmps::solver::tl_detail {

using M3 = Eigen::Matrix3d;

inline M3 load(const std::vector<double>& v, std::size_t i) {
  M3 a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a(r, c) = v[9 * i + std::size_t(3 * r + c)];
  return a;
}
inline void store(std::vector<double>& v, std::size_t i, const M3& a) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v[9 * i + std::size_t(3 * r + c)] = a(r, c);
}

// F completed by the projector on the directions the particle's correction leaves out (none: F).
inline M3 completed(const std::vector<std::int32_t>& slot, const std::vector<double>& proj, std::size_t a, const M3& F) {
  return slot[a] < 0 ? F : M3(F + load(proj, std::size_t(slot[a])));
}

// The hourglass term's constant of a pair, 1/2 alpha V_a V_b W_ab / |X_ab|^2 E_ab (E_ab the mean).
inline double hourglass_constant(double alpha, double Va, double Vb, double w, double r2, double Ea, double Eb) {
  return Va * Vb * 0.5 * alpha * w / r2 * 0.5 * (Ea + Eb);
}

// First Piola-Kirchhoff stress and energy density of F.
inline M3 pk1(StressModel sm, const M3& F, double lam, double mu, double* psi) {
  const M3 I = M3::Identity();
  switch (sm) {
    case StressModel::linear: {
      const M3 e = 0.5 * (F + F.transpose()) - I;
      const double tr = e.trace();
      *psi = 0.5 * lam * tr * tr + mu * (e.array() * e.array()).sum();
      return lam * tr * I + 2 * mu * e;
    }
    case StressModel::svk: {
      const M3 E = 0.5 * (F.transpose() * F - I);
      const double tr = E.trace();
      *psi = 0.5 * lam * tr * tr + mu * (E.array() * E.array()).sum();
      return F * (lam * tr * I + 2 * mu * E);
    }
    case StressModel::neo_hookean: {
      const double J = F.determinant();
      const M3 C = F.transpose() * F;
      const double lnJ = std::log(std::max(J, 1e-12));
      *psi = 0.5 * mu * (C.trace() - 3) - mu * lnJ + 0.5 * lam * lnJ * lnJ;
      const M3 Ci = C.inverse();
      return F * (mu * (I - Ci) + lam * lnJ * Ci);
    }
  }
  return M3::Zero();
}

}  // namespace lungmps::solver::tl_detail
