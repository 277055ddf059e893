#include "solver/tl_corrected.hpp"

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
  nb_ = full_rows(m.pairs);  // the correction matrices and forces sum whole rows
  m_ = &m;
  h_ = m.support / 2;
  L_.assign(9 * m.n, 0);
  F_.assign(9 * m.n, 0);
  PL_.assign(9 * m.n, 0);
  psi_.assign(m.n, 0);
  E_.resize(m.n);
  for (std::size_t i = 0; i < m.n; ++i) E_[i] = m.materials[m.mat[i]].youngs_modulus_pa;
  for_each_particle(m.n, [&](std::size_t a) {
    M3 M = M3::Zero();
    for (auto q = nb_.start[a]; q < nb_.start[a + 1]; ++q) {
      const std::size_t b = nb_.index[q];
      const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
      const double r = Xab.norm();
      const Eigen::Vector3d g = wendland_c2_dr(r, h_) / r * Xab;
      M -= m.volume[b] * g * Xab.transpose();
    }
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
  for_each_particle(m.n, [&](std::size_t a) {
    M3 A = M3::Zero();
    for (auto q = nb_.start[a]; q < nb_.start[a + 1]; ++q) {
      const std::size_t b = nb_.index[q];
      const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
      const Eigen::Vector3d xab(s.x[a] - s.x[b], s.y[a] - s.y[b], s.z[a] - s.z[b]);
      const double r = Xab.norm();
      A -= m.volume[b] * xab * (wendland_c2_dr(r, h_) / r * Xab).transpose();
    }
    const M3 L = load(L_, a);
    const M3 F = A * L.transpose();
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
  for_each_particle(m.n, [&](std::size_t a) {
    const M3 PLa = load(PL_, a);
    M3 Fa;
    if constexpr (Hourglass) Fa = load(F_, a);
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    for (auto q = nb_.start[a]; q < nb_.start[a + 1]; ++q) {
      const std::size_t b = nb_.index[q];
      const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
      const double r = Xab.norm();
      const Eigen::Vector3d g = wendland_c2_dr(r, h_) / r * Xab;
      acc += m.volume[b] * ((PLa + load(PL_, b)) * g);
      if constexpr (Hourglass) {
        const Eigen::Vector3d xab(s.x[a] - s.x[b], s.y[a] - s.y[b], s.z[a] - s.z[b]);
        const double xl = xab.norm();
        const Eigen::Vector3d xh = xab / xl;
        const double delta = ((Fa + load(F_, b)) * Xab - 2 * xab).dot(xh);
        const double E = 0.5 * (E_[a] + E_[b]);
        acc += 0.5 * alpha_ * m.volume[b] * wendland_c2(r, h_) / (r * r) * E * delta * xh;
      }
    }
    f.fx[a] = m.volume[a] * acc[0];
    f.fy[a] = m.volume[a] * acc[1];
    f.fz[a] = m.volume[a] * acc[2];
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
