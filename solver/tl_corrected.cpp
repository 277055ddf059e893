#include "solver/tl_corrected.hpp"

#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace lungmps::solver {

namespace {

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

}  // namespace

void TlCorrected::setup(const Model& m) {
  m_ = &m;
  pairs_.build(m.pairs, omp_get_max_threads());
  h_ = m.support / 2;
  L_.assign(9 * m.n, 0);
  F_.assign(9 * m.n, 0);
  PL_.assign(9 * m.n, 0);
  psi_.assign(m.n, 0);
  E_.resize(m.n);
  for (std::size_t i = 0; i < m.n; ++i) E_[i] = m.materials[m.mat[i]].youngs_modulus_pa;
  // M_a = -sum_b V_b gradW_ab (x) X_ab, each pair once: (b, a) has gradW and X of opposite sign,
  // the same product, and V_a for V_b (accumulated in L_, then inverted in place).
  for_each_pair(m.pairs, [&](std::size_t a, std::size_t b, std::uint64_t) {
    const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
    const double r = Xab.norm();
    const M3 gX = (wendland_c2_dr(r, h_) / r * Xab) * Xab.transpose();
    store(L_, a, load(L_, a) - m.volume[b] * gX);
    store(L_, b, load(L_, b) - m.volume[a] * gX);
  });
  for_each_particle(m.n, [&](std::size_t a) {
    const M3 M = load(L_, a);
    // A particle with too few neighbours for an invertible moment matrix keeps L = I.
    Eigen::FullPivLU<M3> lu(M);
    store(L_, a, lu.isInvertible() && std::fabs(M.determinant()) > 1e-12 * std::pow(M.norm(), 3) ? M3(lu.inverse()) : M3::Identity());
  });
}

double TlCorrected::omega_max(const Model& m) const {
  double c = 0;
  for (const auto& mt : m.materials) c = std::max(c, mt.c_p());
  return 0.897 * c / m.dl * (alpha_ > 1 ? 1 + 0.01 * alpha_ : 1.0);
}

void TlCorrected::deformation(const State& s) {
  const Model& m = *m_;
  // A_a = -sum_b V_b x_ab (x) gradW_ab, each pair once ((b, a): x and gradW both change sign),
  // accumulated in F_; then F_a = A_a L_a^T.
  std::fill(F_.begin(), F_.end(), 0.0);
  pairs_.run_rows([&](std::size_t a, std::uint64_t q0, std::uint64_t q1) {
    M3 Aa = M3::Zero();
    for (auto q = q0; q < q1; ++q) {
      const std::size_t b = m.pairs.index[q];
      const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
      const Eigen::Vector3d xab(s.x[a] - s.x[b], s.y[a] - s.y[b], s.z[a] - s.z[b]);
      const double r = Xab.norm();
      const M3 xg = xab * (wendland_c2_dr(r, h_) / r * Xab).transpose();
      Aa -= m.volume[b] * xg;
      store(F_, b, load(F_, b) - m.volume[a] * xg);
    }
    store(F_, a, load(F_, a) + Aa);
  });
  for_each_particle(m.n, [&](std::size_t a) {
    const M3 L = load(L_, a);
    const M3 F = load(F_, a) * L.transpose();
    store(F_, a, F);
    double psi = 0;
    const M3 P = pk1(model_, F, m.lam_of(a), m.mu_of(a), &psi);
    psi_[a] = psi;
    store(PL_, a, P * L);
  });
}

template <bool Hourglass>
void TlCorrected::force_pass(const State& s, Forces& f) {
  const Model& m = *m_;
  // Each pair once: the pair force V_a V_b [(P_a L_a + P_b L_b) gradW_ab + hourglass] acts on a
  // and, with the opposite sign, on b ((b, a) has gradW, X, x and x/|x| of opposite sign, the same
  // delta).
  f.zero();
  pairs_.run_rows([&](std::size_t a, std::uint64_t q0, std::uint64_t q1) {
    const M3 PLa = load(PL_, a);
    M3 Fa;
    if constexpr (Hourglass) Fa = load(F_, a);
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    for (auto q = q0; q < q1; ++q) {
      const std::size_t b = m.pairs.index[q];
      const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
      const double r = Xab.norm();
      const Eigen::Vector3d g = wendland_c2_dr(r, h_) / r * Xab;
      Eigen::Vector3d fab = (PLa + load(PL_, b)) * g;
      if constexpr (Hourglass) {
        const Eigen::Vector3d xab(s.x[a] - s.x[b], s.y[a] - s.y[b], s.z[a] - s.z[b]);
        const double xl = xab.norm();
        const Eigen::Vector3d xh = xab / xl;
        const double delta = ((Fa + load(F_, b)) * Xab - 2 * xab).dot(xh);
        const double E = 0.5 * (E_[a] + E_[b]);
        fab += 0.5 * alpha_ * wendland_c2(r, h_) / (r * r) * E * delta * xh;
      }
      fab *= m.volume[a] * m.volume[b];
      acc += fab;
      f.fx[b] -= fab[0];
      f.fy[b] -= fab[1];
      f.fz[b] -= fab[2];
    }
    f.fx[a] += acc[0];
    f.fy[a] += acc[1];
    f.fz[a] += acc[2];
  });
}

void TlCorrected::forces(const State& s, Forces& f) {
  deformation(s);
  if (alpha_ > 0) force_pass<true>(s, f);
  else force_pass<false>(s, f);
}

double TlCorrected::strain_energy(const State& s) {
  deformation(s);
  const Model& m = *m_;
  return sum_over_particles(m.n, [&](std::size_t a) { return m.volume[a] * psi_[a]; });
}

void TlCorrected::stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) {
  deformation(s);
  const Model& m = *m_;
  pressure.resize(m.n);
  von_mises.resize(m.n);
  for_each_particle(m.n, [&](std::size_t a) {
    const M3 F = load(F_, a);
    const M3 P = load(PL_, a) * load(L_, a).inverse();
    const double J = F.determinant();
    const M3 sig = (J > 1e-12 ? 1 / J : 1.0) * P * F.transpose();  // Cauchy stress
    const double mean = sig.trace() / 3;
    const M3 dev = sig - mean * M3::Identity();
    pressure[a] = -mean;
    von_mises[a] = std::sqrt(1.5 * (dev.array() * dev.array()).sum());
  });
}

}  // namespace lungmps::solver
