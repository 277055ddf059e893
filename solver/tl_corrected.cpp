#include "solver/tl_corrected.hpp"

#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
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

// F completed by the projector on the directions the particle's correction leaves out (none: F).
inline M3 completed(const std::vector<std::int32_t>& slot, const std::vector<double>& proj, std::size_t a, const M3& F) {
  return slot[a] < 0 ? F : M3(F + load(proj, std::size_t(slot[a])));
}

// Column k of a symmetric Hessian stored as (xx, yy, zz, xy, yz, zx).
inline Eigen::Vector3d hcol(const double* h, int k) {
  switch (k) {
    case 0: return {h[0], h[3], h[5]};
    case 1: return {h[3], h[1], h[4]};
    default: return {h[5], h[4], h[2]};
  }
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
  // L_a = M_a^+ : M_a is symmetric (gradW lies along X); a direction its neighbourhood hardly spans
  // (an eigenvalue below kWeak of the largest: a sheet one site thick, a line, a lone particle) is
  // not inverted: L has 0 there and F_a gets that direction's projector N_a (no strain is read along
  // a direction no neighbour measures). The blind inverse - or L = I where M was singular, whose F
  // at rest is M_a itself, not I - put one sheet particle at 1.2e6 rad/s.
  // The projectors are kept for the few particles that have one (null_of_: their slot, -1 for none).
  std::vector<M3> nul(m.n, M3::Zero());
  std::vector<char> weak(m.n, 0);
  for_each_particle(m.n, [&](std::size_t a) {
    Eigen::SelfAdjointEigenSolver<M3> es(load(L_, a));
    const auto& ev = es.eigenvalues();
    const double top = ev.maxCoeff();
    Eigen::Vector3d inv, out;
    for (int k = 0; k < 3; ++k) {
      const bool ok = top > 0 && ev[k] > kWeak * top;
      inv[k] = ok ? 1.0 / ev[k] : 0.0;
      out[k] = ok ? 0.0 : 1.0;
      weak[a] = char(weak[a] | !ok);
    }
    if (!weak[a]) {  // well conditioned (a lattice's faces, edges and corners: ratios 0.47 and up)
      store(L_, a, M3(Eigen::FullPivLU<M3>(load(L_, a)).inverse()));
      return;
    }
    const M3 V = es.eigenvectors();
    store(L_, a, M3(V * inv.asDiagonal() * V.transpose()));
    nul[a] = V * out.asDiagonal() * V.transpose();
  });
  null_of_.assign(m.n, -1);
  null_.clear();
  for (std::size_t a = 0; a < m.n; ++a)
    if (weak[a]) {
      null_of_[a] = std::int32_t(null_.size() / 9);
      null_.resize(null_.size() + 9);
      store(null_, std::size_t(null_of_[a]), nul[a]);
    }
  if (quadratic_) {
    if (cell_) {
      dF_.assign(27 * m.n, 0);
      Q_.assign(27 * m.n, 0);
    }
    quadratic_weights();
  }
}

void TlCorrected::quadratic_weights() {
  const Model& m = *m_;
  using V9 = Eigen::Matrix<double, 9, 1>;
  using M9 = Eigen::Matrix<double, 9, 9>;
  auto basis = [&](double sx, double sy, double sz) {
    V9 p;
    p << sx, sy, sz, sx * sx, sy * sy, sz * sz, sx * sy, sy * sz, sz * sx;
    return p;
  };
  // M_a over all neighbours (each pair once, to both ends: s_ba = -s_ab, the quadratic terms even).
  std::vector<M9> M(m.n, M9::Zero());
  for_each_pair(m.pairs, [&](std::size_t a, std::size_t b, std::uint64_t) {
    const double sx = (m.X[b] - m.X[a]) / h_, sy = (m.Y[b] - m.Y[a]) / h_, sz = (m.Z[b] - m.Z[a]) / h_;
    const double w = wendland_c2(h_ * std::sqrt(sx * sx + sy * sy + sz * sz), h_);
    const V9 pab = basis(sx, sy, sz), pba = basis(-sx, -sy, -sz);
    M[a] += m.volume[b] * w * pab * pab.transpose();
    M[b] += m.volume[a] * w * pba * pba.transpose();
  });
  // A particle whose neighbourhood does not determine a quadratic well keeps the first-order weights
  // V_b L_a gradW_ab: an eigenvalue of M_a below 1e-3 of the largest. A lattice's interior has 0.20,
  // its faces, edges and corners 9.4e-3, 9.2e-3 and 8.9e-3 (support 2.6 spacings), a sheet two sites
  // thick 1e-16; on a real particle set (the Learn2Reg lungs at 7 mm) the cut-off 1e-8 let fits
  // between through whose weights raised the measured highest frequency to 5.3e6 rad/s (the lattice
  // estimate 248) and tore the set in ten steps; at 1e-3 it is 1,719 rad/s (docs/study.md).
  std::vector<M9> Minv(m.n);
  std::vector<char> full(m.n, 0);
  for_each_particle(m.n, [&](std::size_t a) {
    Eigen::SelfAdjointEigenSolver<M9> es(M[a]);
    const auto& ev = es.eigenvalues();
    const double top = ev.maxCoeff();
    full[a] = top > 0 && ev.minCoeff() > 1e-3 * top;
    if (full[a]) Minv[a] = es.eigenvectors() * ev.cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
  });
  first_order_ = 0;
  for (char c : full) first_order_ += !c;
  const std::size_t np = m.pairs.index.size();
  Gab_.assign(3 * np, 0);
  Gba_.assign(3 * np, 0);
  if (cell_) {
    Hab_.assign(6 * np, 0);
    Hba_.assign(6 * np, 0);
  }
  // The Hessian weights from the quadratic coefficients (p's last six: s_x^2 .. s_z s_x, s = r / h):
  // H_xx = 2 c3 / h^2, H_yy = 2 c4 / h^2, H_zz = 2 c5 / h^2, H_xy = c6 / h^2, H_yz = c7 / h^2, H_zx = c8 / h^2.
  auto hessian = [&](const V9& c, double* out) {
    const double k = 1 / (h_ * h_);
    out[0] = 2 * c[3] * k, out[1] = 2 * c[4] * k, out[2] = 2 * c[5] * k;
    out[3] = c[6] * k, out[4] = c[7] * k, out[5] = c[8] * k;
  };
  for_each_pair(m.pairs, [&](std::size_t a, std::size_t b, std::uint64_t q) {
    const double sx = (m.X[b] - m.X[a]) / h_, sy = (m.Y[b] - m.Y[a]) / h_, sz = (m.Z[b] - m.Z[a]) / h_;
    const double w = wendland_c2(h_ * std::sqrt(sx * sx + sy * sy + sz * sz), h_);
    // First order: G_ab = V_b L_a gradW_ab with gradW_ab = W'(r) (X_a - X_b)/r, G_ba = V_a L_b gradW_ba.
    const Eigen::Vector3d Xab(m.X[a] - m.X[b], m.Y[a] - m.Y[b], m.Z[a] - m.Z[b]);
    const double r = Xab.norm();
    const Eigen::Vector3d gW = wendland_c2_dr(r, h_) / r * Xab;
    const V9 ca = full[a] ? V9(Minv[a] * (m.volume[b] * w * basis(sx, sy, sz))) : V9::Zero();
    const V9 cb = full[b] ? V9(Minv[b] * (m.volume[a] * w * basis(-sx, -sy, -sz))) : V9::Zero();
    const Eigen::Vector3d ga = full[a] ? Eigen::Vector3d(ca.head<3>() / h_) : Eigen::Vector3d(m.volume[b] * (load(L_, a) * gW));
    const Eigen::Vector3d gb = full[b] ? Eigen::Vector3d(cb.head<3>() / h_) : Eigen::Vector3d(-m.volume[a] * (load(L_, b) * gW));
    if (cell_) {  // a first-order particle has no Hessian (zeros): no cell term
      if (full[a]) hessian(ca, &Hab_[6 * q]);
      if (full[b]) hessian(cb, &Hba_[6 * q]);
    }
    for (int c = 0; c < 3; ++c) {
      Gab_[3 * q + std::size_t(c)] = ga[c];
      Gba_[3 * q + std::size_t(c)] = gb[c];
    }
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
  if (quadratic_) {
    // F_a = sum_b (x_b - x_a) (x) G_ab, each pair once: b's term has -(x_b - x_a) and G_ba.
    if (cell_) std::fill(dF_.begin(), dF_.end(), 0.0);
    pairs_.run_rows([&](std::size_t a, std::uint64_t q0, std::uint64_t q1) {
      M3 Fa = M3::Zero();
      std::array<M3, 3> dFa{M3::Zero(), M3::Zero(), M3::Zero()};
      for (auto q = q0; q < q1; ++q) {
        const std::size_t b = m.pairs.index[q];
        const Eigen::Vector3d d(s.x[b] - s.x[a], s.y[b] - s.y[a], s.z[b] - s.z[a]);
        Fa += d * Eigen::Vector3d(Gab_[3 * q], Gab_[3 * q + 1], Gab_[3 * q + 2]).transpose();
        store(F_, b, load(F_, b) - d * Eigen::Vector3d(Gba_[3 * q], Gba_[3 * q + 1], Gba_[3 * q + 2]).transpose());
        if (cell_) {
          // dF_k = sum_b (x_b - x_a) (x) H_ab(:, k), the Hessian column k of each end.
          for (int k = 0; k < 3; ++k) {
            dFa[std::size_t(k)] += d * hcol(&Hab_[6 * q], k).transpose();
            store(dF_, 3 * b + std::size_t(k), load(dF_, 3 * b + std::size_t(k)) - d * hcol(&Hba_[6 * q], k).transpose());
          }
        }
      }
      store(F_, a, load(F_, a) + Fa);
      if (cell_)
        for (std::size_t k = 0; k < 3; ++k) store(dF_, 3 * a + k, load(dF_, 3 * a + k) + dFa[k]);
    });
    for_each_particle(m.n, [&](std::size_t a) {
      const M3 F = completed(null_of_, null_, a, load(F_, a));
      store(F_, a, F);
      double psi = 0;
      M3 P = pk1(model_, F, m.lam_of(a), m.mu_of(a), &psi);  // P_a (no L with G)
      if (cell_) {
        // The cell's own strain gradient (see the header): psi += c sum_k dE_k : C : dE_k / 2,
        // c = V^(2/3) / 12; P += c sum_k dF_k S_k, Q_k = c F S_k, S_k = C : dE_k.
        const double c = std::cbrt(m.volume[a]) * std::cbrt(m.volume[a]) / 12, lam = m.lam_of(a), mu = m.mu_of(a);
        for (std::size_t k = 0; k < 3; ++k) {
          const M3 dFk = load(dF_, 3 * a + k);
          const M3 dE = 0.5 * (F.transpose() * dFk + dFk.transpose() * F);
          const M3 S = lam * dE.trace() * M3::Identity() + 2 * mu * dE;
          psi += 0.5 * c * (dE.array() * S.array()).sum();
          P += c * dFk * S;
          store(Q_, 3 * a + k, c * F * S);
        }
      }
      if (!m.stress_free.empty() && m.stress_free[a]) {  // a ghost: no energy of its own
        P.setZero(), psi = 0;
        if (cell_)
          for (std::size_t k = 0; k < 3; ++k) store(Q_, 3 * a + k, M3::Zero());
      }
      store(PL_, a, P);
      psi_[a] = psi;
    });
    return;
  }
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
    const M3 F = completed(null_of_, null_, a, load(F_, a) * L.transpose());
    store(F_, a, F);
    double psi = 0;
    M3 P = pk1(model_, F, m.lam_of(a), m.mu_of(a), &psi);
    if (!m.stress_free.empty() && m.stress_free[a]) P.setZero(), psi = 0;  // a ghost: no energy of its own
    psi_[a] = psi;
    store(PL_, a, P * L);
  });
}

template <bool Hourglass, bool Quadratic>
void TlCorrected::force_pass(const State& s, Forces& f) {
  const Model& m = *m_;
  // Each pair once, to a and with the opposite sign to b ((b, a) has gradW, X, x and x/|x| of
  // opposite sign, the same delta): first order V_a V_b (P_a L_a + P_b L_b) gradW_ab; quadratic
  // V_a P_a G_ab - V_b P_b G_ba (+ the cells' V_a Q_k,a H_ab(:, k) - V_b Q_k,b H_ba(:, k)); then the
  // hourglass term.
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
      Eigen::Vector3d fab;
      if constexpr (Quadratic) {
        fab = m.volume[a] * (PLa * Eigen::Vector3d(Gab_[3 * q], Gab_[3 * q + 1], Gab_[3 * q + 2])) -
              m.volume[b] * (load(PL_, b) * Eigen::Vector3d(Gba_[3 * q], Gba_[3 * q + 1], Gba_[3 * q + 2]));
        if (cell_)
          for (std::size_t k = 0; k < 3; ++k)
            fab += m.volume[a] * (load(Q_, 3 * a + k) * hcol(&Hab_[6 * q], int(k))) -
                   m.volume[b] * (load(Q_, 3 * b + k) * hcol(&Hba_[6 * q], int(k)));
      } else {
        fab = m.volume[a] * m.volume[b] * ((PLa + load(PL_, b)) * (wendland_c2_dr(r, h_) / r * Xab));
      }
      if constexpr (Hourglass) {
        const Eigen::Vector3d xab(s.x[a] - s.x[b], s.y[a] - s.y[b], s.z[a] - s.z[b]);
        const Eigen::Vector3d xh = xab / xab.norm();
        const double delta = ((Fa + load(F_, b)) * Xab - 2 * xab).dot(xh);
        fab += m.volume[a] * m.volume[b] * 0.5 * alpha_ * wendland_c2(r, h_) / (r * r) * 0.5 * (E_[a] + E_[b]) * delta * xh;
      }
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
  if (quadratic_) {
    if (alpha_ > 0) force_pass<true, true>(s, f);
    else force_pass<false, true>(s, f);
  } else if (alpha_ > 0) {
    force_pass<true, false>(s, f);
  } else {
    force_pass<false, false>(s, f);
  }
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
    const M3 P = quadratic_ ? load(PL_, a) : M3(load(PL_, a) * load(L_, a).inverse());
    const double J = F.determinant();
    const M3 sig = (J > 1e-12 ? 1 / J : 1.0) * P * F.transpose();  // Cauchy stress
    const double mean = sig.trace() / 3;
    const M3 dev = sig - mean * M3::Identity();
    pressure[a] = -mean;
    von_mises[a] = std::sqrt(1.5 * (dev.array() * dev.array()).sum());
  });
}

}  // namespace lungmps::solver
