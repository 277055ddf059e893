#include "solver/tl_corrected.hpp"

#include "solver/mps_song.hpp"
#include "solver/tl_corrected_ops.hpp"

#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>

namespace lungmps::solver {

using namespace tl_detail;

void TlCorrected::deformation(const State& s) {
  const Model& m = *m_;
  // F_a = sum_b (x_b - x_a) (x) G_ab from the pair weights (first order or quadratic: setup), then
  // each particle's stress, energy and T_a.
  gather_weights(s);
  for_each_particle(m.n, [&](std::size_t a) {
    const std::size_t K = KP_;  // the row stride
    const double* D = &D_[3 * K * a];
    M3 F0;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) F0(i, j) = D[std::size_t(i) * K + std::size_t(j)];
    const M3 F = completed(null_of_, null_, a, quadratic_ ? F0 : M3(F0 * load(L_, a).transpose()));
    store(F_, a, F);
    double psi = 0;
    M3 P = pk1(model_, F, m.lam_of(a), m.mu_of(a), &psi);
    std::array<M3, 3> Q;
    if (cell_) {
      // The cell's own strain gradient (see the header): psi += c sum_k dE_k : C : dE_k / 2,
      // c = V^(2/3) / 12; P += c sum_k dF_k S_k, Q_k = c F S_k, S_k = C : dE_k. dF_k(i, j) = D(i, slot(j, k)),
      // the Hessian weight (j, k)'s column of D.
      static constexpr int slot[3][3] = {{3, 6, 8}, {6, 4, 7}, {8, 7, 5}};
      const double c = cell_c_[a], lam = m.lam_of(a), mu = m.mu_of(a);
      for (std::size_t k = 0; k < 3; ++k) {
        M3 dFk;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) dFk(i, j) = D[std::size_t(i) * K + std::size_t(slot[j][k])];
        const M3 dE = 0.5 * (F.transpose() * dFk + dFk.transpose() * F);
        const M3 S = lam * dE.trace() * M3::Identity() + 2 * mu * dE;
        psi += 0.5 * c * (dE.array() * S.array()).sum();
        P += c * dFk * S;
        Q[k] = c * F * S;
      }
    }
    if (!m.stress_free.empty() && m.stress_free[a]) {  // a ghost: no energy of its own
      P.setZero(), psi = 0;
      for (auto& q : Q) q.setZero();
    }
    store(PL_, a, P);
    psi_[a] = psi;
    // T_a = V_a [P_a | the cells' Q_k columns paired with the Hessian weights' slots]: the force of a
    // pair is T_a w_ab - T_b w_ba (force_pass). sum_k Q_k H(:, k) = xx Q_0(:,0) + yy Q_1(:,1) +
    // zz Q_2(:,2) + xy (Q_0(:,1) + Q_1(:,0)) + yz (Q_1(:,2) + Q_2(:,1)) + zx (Q_0(:,2) + Q_2(:,0)).
    double* T = &T_[3 * K * a];
    const double V = m.volume[a];
    const M3 PT = quadratic_ ? P : M3(P * load(L_, a));  // first order: T_a = V_a P_a L_a
    for (int i = 0; i < 3; ++i) {
      double* row = T + std::size_t(i) * K;
      for (int j = 0; j < 3; ++j) row[j] = V * PT(i, j);
      if (cell_) {
        row[3] = V * Q[0](i, 0), row[4] = V * Q[1](i, 1), row[5] = V * Q[2](i, 2);
        row[6] = V * (Q[0](i, 1) + Q[1](i, 0)), row[7] = V * (Q[1](i, 2) + Q[2](i, 1)), row[8] = V * (Q[0](i, 2) + Q[2](i, 0));
      }
    }
  });
}

namespace {

// The row kernels of the pair passes, each built for AVX-512, AVX2 + FMA and baseline x86-64 and
// picked at run time (as mps_song's: set_pair_kernel_isa); plain loops over raw arrays, so that
// the compiler vectorises them for each target.
using Rows = TlCorrected::RowsView;

// Four doubles as one vector (GCC's vector extension: AVX2 or AVX-512 code in those builds, two
// SSE2 halves in the base one); unaligned, and allowed to alias the double arrays it is read from.
typedef double v4d __attribute__((vector_size(32), aligned(8), may_alias));

// First order, the pair's X = X_a - X_b, its Wendland C2 gradient gw = W'(r) X / r and W(r).
__attribute__((always_inline)) inline void pair_gradient(const Rows& g, std::size_t a, std::size_t b, double X[3], double& w, v4d& gw) {
  X[0] = g.X[a] - g.X[b], X[1] = g.Y[a] - g.Y[b], X[2] = g.Z[a] - g.Z[b];
  const double r = std::sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]), dwr = wendland_c2_dr(r, g.h) / r;
  w = wendland_c2(r, g.h);
  gw = v4d{dwr * X[0], dwr * X[1], dwr * X[2], 0};
}

// The hourglass term of a pair: c_ab delta_ab x_ab / |x_ab| with delta_ab = ((F_a + F_b) X_ab - 2 x_ab) . x_ab/|x_ab|.
__attribute__((always_inline)) inline void hourglass_pair(const Rows& g, std::size_t a, std::size_t b, const double X[3], double c_ab,
                                                          double f[3]) {
  const double* __restrict Fa = g.F + 9 * a, * __restrict Fb = g.F + 9 * b;
  const double xab[3] = {g.x[a] - g.x[b], g.y[a] - g.y[b], g.z[a] - g.z[b]};
  const double inv = 1 / std::sqrt(xab[0] * xab[0] + xab[1] * xab[1] + xab[2] * xab[2]);
  double delta = 0;
  for (int i = 0; i < 3; ++i) {
    double y = -2 * xab[i];
    for (int j = 0; j < 3; ++j) y += (Fa[3 * i + j] + Fb[3 * i + j]) * X[j];
    delta += y * xab[i] * inv;
  }
  const double c = c_ab * delta * inv;
  for (int i = 0; i < 3; ++i) f[i] += c * xab[i];
}

// D_a = sum_b (x_b - x_a) (x) w_ab over row a; b's share -(x_b - x_a) (x) w_ba. Rows of KP
// (the K weights padded with zeros to whole vectors).
template <int KP>
__attribute__((always_inline)) inline void gather_body(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) {
  constexpr int NV = KP / 4;
  v4d Da[3 * NV] = {};
  for (auto q = q0; q < q1; ++q) {
    const std::size_t b = g.index[q];
    const double d[3] = {g.x[b] - g.x[a], g.y[b] - g.y[a], g.z[b] - g.z[a]};
    const v4d *wa = reinterpret_cast<const v4d*>(g.wab + KP * q), *wb = reinterpret_cast<const v4d*>(g.wba + KP * q);
    v4d* Db = reinterpret_cast<v4d*>(g.D + 3 * KP * b);
    for (int i = 0; i < 3; ++i)
      for (int v = 0; v < NV; ++v) {
        Da[i * NV + v] += d[i] * wa[v];
        Db[i * NV + v] -= d[i] * wb[v];
      }
  }
  v4d* D = reinterpret_cast<v4d*>(g.D + 3 * KP * a);
  for (int v = 0; v < 3 * NV; ++v) D[v] += Da[v];
}

// f_ab = T_a w_ab - T_b w_ba (+ the hourglass term hg_ab delta_ab x_ab/|x_ab|) to a, minus it to b.
template <bool Hourglass, int KP>
__attribute__((always_inline)) inline void force_body(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) {
  constexpr int NV = KP / 4;
  v4d Ta[3 * NV];
  for (int v = 0; v < 3 * NV; ++v) Ta[v] = reinterpret_cast<const v4d*>(g.T + 3 * KP * a)[v];
  double acc[3] = {0, 0, 0};
  for (auto q = q0; q < q1; ++q) {
    const std::size_t b = g.index[q];
    const v4d* Tb = reinterpret_cast<const v4d*>(g.T + 3 * KP * b);
    const v4d *wa = reinterpret_cast<const v4d*>(g.wab + KP * q), *wb = reinterpret_cast<const v4d*>(g.wba + KP * q);
    double f[3];
    for (int i = 0; i < 3; ++i) {
      v4d t = Ta[i * NV] * wa[0] - Tb[i * NV] * wb[0];
      for (int v = 1; v < NV; ++v) t += Ta[i * NV + v] * wa[v] - Tb[i * NV + v] * wb[v];
      f[i] = (t[0] + t[1]) + (t[2] + t[3]);
    }
    if constexpr (Hourglass) {
      const double X[3] = {g.X[a] - g.X[b], g.Y[a] - g.Y[b], g.Z[a] - g.Z[b]};
      hourglass_pair(g, a, b, X, g.hg[q], f);
    }
    acc[0] += f[0], acc[1] += f[1], acc[2] += f[2];
    g.fx[b] -= f[0], g.fy[b] -= f[1], g.fz[b] -= f[2];
  }
  g.fx[a] += acc[0], g.fy[a] += acc[1], g.fz[a] += acc[2];
}

// First order: D_a += V_b (x_b - x_a) (x) gradW_ab, D_b += V_a (x_b - x_a) (x) gradW_ab.
__attribute__((always_inline)) inline void gather_fo_body(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) {
  v4d Da[3] = {};
  for (auto q = q0; q < q1; ++q) {
    const std::size_t b = g.index[q];
    double X[3], w;
    v4d gw;
    pair_gradient(g, a, b, X, w, gw);
    const double d[3] = {g.x[b] - g.x[a], g.y[b] - g.y[a], g.z[b] - g.z[a]};
    v4d* Db = reinterpret_cast<v4d*>(g.D + 12 * b);
    for (int i = 0; i < 3; ++i) {
      Da[i] += (g.V[b] * d[i]) * gw;
      Db[i] += (g.V[a] * d[i]) * gw;
    }
  }
  v4d* D = reinterpret_cast<v4d*>(g.D + 12 * a);
  for (int i = 0; i < 3; ++i) D[i] += Da[i];
}

// First order: f_ab = (V_b T_a + V_a T_b) gradW_ab (+ the hourglass term) to a, minus it to b.
template <bool Hourglass>
__attribute__((always_inline)) inline void force_fo_body(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) {
  v4d Ta[3];
  for (int i = 0; i < 3; ++i) Ta[i] = reinterpret_cast<const v4d*>(g.T + 12 * a)[i];
  double acc[3] = {0, 0, 0};
  for (auto q = q0; q < q1; ++q) {
    const std::size_t b = g.index[q];
    double X[3], w;
    v4d gw;
    pair_gradient(g, a, b, X, w, gw);
    const v4d* Tb = reinterpret_cast<const v4d*>(g.T + 12 * b);
    double f[3];
    for (int i = 0; i < 3; ++i) {
      const v4d t = (g.V[b] * Ta[i] + g.V[a] * Tb[i]) * gw;
      f[i] = (t[0] + t[1]) + (t[2] + t[3]);
    }
    if constexpr (Hourglass) {
      const double r2 = X[0] * X[0] + X[1] * X[1] + X[2] * X[2];
      hourglass_pair(g, a, b, X, hourglass_constant(g.alpha, g.V[a], g.V[b], w, r2, g.E[a], g.E[b]), f);
    }
    acc[0] += f[0], acc[1] += f[1], acc[2] += f[2];
    g.fx[b] -= f[0], g.fy[b] -= f[1], g.fz[b] -= f[2];
  }
  g.fx[a] += acc[0], g.fy[a] += acc[1], g.fz[a] += acc[2];
}

using RowKernel = void (*)(const Rows&, std::size_t, std::uint64_t, std::uint64_t);
// NAME_avx512, NAME_avx2 and NAME_base, each the row body (the macro's rest, an instantiated body) built for its target.
#define LUNGMPS_TL_ROW_KERNELS(NAME, ...)                                                                                          \
  __attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))) void NAME##_avx512(const Rows& g, std::size_t a, std::uint64_t q0, \
                                                                                   std::uint64_t q1) {                             \
    __VA_ARGS__(g, a, q0, q1);                                                                                                     \
  }                                                                                                                                \
  __attribute__((target("avx2,fma"))) void NAME##_avx2(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) {         \
    __VA_ARGS__(g, a, q0, q1);                                                                                                     \
  }                                                                                                                                \
  void NAME##_base(const Rows& g, std::size_t a, std::uint64_t q0, std::uint64_t q1) { __VA_ARGS__(g, a, q0, q1); }
LUNGMPS_TL_ROW_KERNELS(gather3, gather_body<4>)
LUNGMPS_TL_ROW_KERNELS(gather9, gather_body<12>)
LUNGMPS_TL_ROW_KERNELS(force_hg3, force_body<true, 4>)
LUNGMPS_TL_ROW_KERNELS(force_hg9, force_body<true, 12>)
LUNGMPS_TL_ROW_KERNELS(force3, force_body<false, 4>)
LUNGMPS_TL_ROW_KERNELS(force9, force_body<false, 12>)
LUNGMPS_TL_ROW_KERNELS(gather_fo, gather_fo_body)
LUNGMPS_TL_ROW_KERNELS(force_fo_hg, force_fo_body<true>)
LUNGMPS_TL_ROW_KERNELS(force_fo, force_fo_body<false>)
#undef LUNGMPS_TL_ROW_KERNELS

RowKernel pick(RowKernel avx512, RowKernel avx2, RowKernel base) {
  const int level = pair_kernel_isa_level();
  return level == 2 ? avx512 : level == 1 ? avx2 : base;
}

}  // namespace

TlCorrected::RowsView TlCorrected::rows(const State& s, Forces* f) {
  const Model& m = *m_;
  return {m.pairs.index.data(),
          m.X.data(),
          m.Y.data(),
          m.Z.data(),
          s.x.data(),
          s.y.data(),
          s.z.data(),
          Wab_.data(),
          Wba_.data(),
          T_.data(),
          F_.data(),
          hg_.data(),
          m.volume.data(),
          E_.data(),
          h_,
          alpha_,
          D_.data(),
          f ? f->fx.data() : nullptr,
          f ? f->fy.data() : nullptr,
          f ? f->fz.data() : nullptr};
}

void TlCorrected::gather_weights(const State& s) {
  // D_a = sum_b (x_b - x_a) (x) w_ab (3 x K: F_a in its first three columns, and with the cell's
  // Hessian weights the columns dF_k is read from), each pair once: b's term has -(x_b - x_a) and w_ba.
  std::fill(D_.begin(), D_.end(), 0.0);
  const Rows g = rows(s, nullptr);
  const RowKernel k = !quadratic_ ? pick(gather_fo_avx512, gather_fo_avx2, gather_fo_base)
                      : cell_     ? pick(gather9_avx512, gather9_avx2, gather9_base)
                                  : pick(gather3_avx512, gather3_avx2, gather3_base);
  pairs_.run_rows([&](std::size_t a, std::uint64_t q0, std::uint64_t q1) { k(g, a, q0, q1); });
}

void TlCorrected::force_pass(const State& s, Forces& f) {
  // Each pair once, to a and with the opposite sign to b ((b, a) has gradW, X, x and x/|x| of
  // opposite sign, the same delta): T_a w_ab - T_b w_ba (K weights per pair end: 3, or 9 with the
  // cell's Hessian; first order, V_a V_b (P_a L_a + P_b L_b) gradW_ab), then the hourglass term.
  f.zero();
  const Rows g = rows(s, &f);
  const bool hgl = alpha_ > 0;
  const RowKernel k =
      !quadratic_
          ? (hgl ? pick(force_fo_hg_avx512, force_fo_hg_avx2, force_fo_hg_base) : pick(force_fo_avx512, force_fo_avx2, force_fo_base))
      : cell_ ? (hgl ? pick(force_hg9_avx512, force_hg9_avx2, force_hg9_base) : pick(force9_avx512, force9_avx2, force9_base))
              : (hgl ? pick(force_hg3_avx512, force_hg3_avx2, force_hg3_base) : pick(force3_avx512, force3_avx2, force3_base));
  pairs_.run_rows([&](std::size_t a, std::uint64_t q0, std::uint64_t q1) { k(g, a, q0, q1); });
}

void TlCorrected::forces(const State& s, Forces& f) {
  deformation(s);
  force_pass(s, f);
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
    const M3 P = load(PL_, a);
    const double J = F.determinant();
    const M3 sig = (J > 1e-12 ? 1 / J : 1.0) * P * F.transpose();  // Cauchy stress
    const double mean = sig.trace() / 3;
    const M3 dev = sig - mean * M3::Identity();
    pressure[a] = -mean;
    von_mises[a] = std::sqrt(1.5 * (dev.array() * dev.array()).sum());
  });
}

}  // namespace lungmps::solver
