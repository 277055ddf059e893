// The corrected total-Lagrangian formulation's reference configuration (solver/tl_corrected.hpp):
// the kernel correction of each particle, the projector on the directions it leaves out, the
// quadratic weights and the largest frequency for the time step.
#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>

#include "solver/mps_song.hpp"
#include "solver/tl_corrected.hpp"
#include "solver/tl_corrected_ops.hpp"

namespace lungmps::solver {

using namespace tl_detail;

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
  // The hourglass term's constant of each pair, 1/2 alpha V_a V_b W_ab / |X_ab|^2 E_ab (reference
  // configuration: computed once; the quadratic gradients, whose pairs carry their weights anyway).
  hg_.clear();
  if (alpha_ > 0 && quadratic_) {
    hg_.assign(m.pairs.index.size(), 0);
    for_each_pair(m.pairs, [&](std::size_t a, std::size_t b, std::uint64_t q) {
      const double r =
          std::sqrt((m.X[a] - m.X[b]) * (m.X[a] - m.X[b]) + (m.Y[a] - m.Y[b]) * (m.Y[a] - m.Y[b]) + (m.Z[a] - m.Z[b]) * (m.Z[a] - m.Z[b]));
      hg_[q] = hourglass_constant(alpha_, m.volume[a], m.volume[b], wendland_c2(r, h_), r * r, E_[a], E_[b]);
    });
  }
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
  // at rest is M_a itself, not I - put one sheet particle at 1.2e6 rad/s. An eigenvalue below kFloor
  // (M is I in a full neighbourhood; a lattice's least, a corner's, is 0.22-0.25) is inverted as
  // kFloor: no particle's correction magnifies more than a lattice corner's, and F_a gets the rest,
  // (1 - lambda / kFloor) of that direction's projector, so that F = I at rest still (a strain along
  // it is read at lambda / kFloor of itself: that particle is softer there). On Learn2Reg's
  // raw 7 mm set that takes the highest frequency from 1,140 to 660 rad/s (lattice 248; the mode on a
  // diagonal staircase ridge) and the lung-traction error from 4.9 to 4.7 %; a lattice's bits are
  // unchanged.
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
      inv[k] = ok ? 1.0 / std::max(ev[k], kFloor) : 0.0;
      const bool plain = ok && ev[k] >= kFloor;
      out[k] = plain ? 0.0 : 1.0 - ev[k] * inv[k];
      weak[a] = char(weak[a] | !plain);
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
  KP_ = cell_ ? 12 : 4;
  cell_c_.clear();
  if (cell_)
    for (std::size_t a = 0; a < m.n; ++a) cell_c_.push_back(std::cbrt(m.volume[a]) * std::cbrt(m.volume[a]) / 12);
  D_.assign(3 * KP_ * m.n, 0);
  T_.assign(3 * KP_ * m.n, 0);
  if (quadratic_) {
    quadratic_weights();
    return;
  }
  // First order: the kernel gradient is evaluated per pair in each pass (no per-pair storage: the
  // first-order set stays at its memory), D_a = sum_b V_b (x_b - x_a) (x) gradW_ab and F_a = D_a L_a^T.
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
  // V_b L_a gradW_ab: an eigenvalue of M_a below 5e-3 of the largest. A lattice's interior has 0.20,
  // its faces, edges and corners 9.4e-3, 9.2e-3 and 8.9e-3 (support 2.6 spacings), a sheet two sites
  // thick 1e-16; on a real particle set (the Learn2Reg lungs at 7 mm) the cut-off 1e-8 let fits
  // between through whose weights raised the measured highest frequency to 5.3e6 rad/s (the lattice
  // estimate 248) and tore the set in ten steps; at 1e-3 it is 1,716 rad/s, at 5e-3 1,322 (and the
  // lung-traction error 10.99 -> 10.73 %; docs/study.md).
  std::vector<M9> Minv(m.n);
  std::vector<char> full(m.n, 0);
  for_each_particle(m.n, [&](std::size_t a) {
    Eigen::SelfAdjointEigenSolver<M9> es(M[a]);
    const auto& ev = es.eigenvalues();
    const double top = ev.maxCoeff();
    full[a] = top > 0 && ev.minCoeff() > 5e-3 * top;
    if (full[a]) Minv[a] = es.eigenvectors() * ev.cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
  });
  first_order_ = 0;
  for (char c : full) first_order_ += !c;
  // A particle with its own quadratic fit reads F from it alone: the first order's completion (a
  // sheet's left-out direction, a floored eigenvalue's remainder) belongs to the first-order weights.
  for (std::size_t a = 0; a < m.n; ++a)
    if (full[a]) null_of_[a] = -1;
  const std::size_t np = m.pairs.index.size();
  Wab_.assign(KP_ * np, 0);
  Wba_.assign(KP_ * np, 0);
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
      if (full[a]) hessian(ca, &Wab_[KP_ * q + 3]);
      if (full[b]) hessian(cb, &Wba_[KP_ * q + 3]);
    }
    for (int c = 0; c < 3; ++c) {
      Wab_[KP_ * q + std::size_t(c)] = ga[c];
      Wba_[KP_ * q + std::size_t(c)] = gb[c];
    }
  });
}

double TlCorrected::omega_max(const Model& m) const { return 0.897 * m.max_c_p() / m.dl * (alpha_ > 1 ? 1 + 0.01 * alpha_ : 1.0); }

}  // namespace lungmps::solver
