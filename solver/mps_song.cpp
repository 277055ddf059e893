#include "solver/mps_song.hpp"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "particles/error.hpp"

namespace lungmps::solver {

namespace {
constexpr double kD = 3.0;

// Per-pair kinematics of the energy and stress kernels (the force pass has the same equations in
// chunk_forces_body, in SIMD lanes): two square roots and two divisions (1/|r0| serves the weight
// re/|r0| - 1 and 1/|r0|^2; the mean rotation's matrix is built from the unnormalised quaternion
// sum with the factor 2/|q|^2 instead of normalising it).
struct Pair {
  double r[3], r0[3], Rr0[3], u[3];
  double rlen, r0len, inv_r0, w0;
};

// R_ij r0 with R_ij the sign-aligned mean rotation of q_i and q_j (q and -q are the same rotation;
// solver.md 1.3 item 8): q = q_i + sign(q_i . q_j) q_j, R(q / |q|) = I + (2 / |q|^2) [the quadratic
// terms of q]. Branch-free, so that the chunk kernel below vectorizes.
__attribute__((always_inline)) inline void mean_rotation_apply(double wi, double xi, double yi, double zi, double wj, double xj, double yj,
                                                               double zj, double ax, double ay, double az, double& px, double& py,
                                                               double& pz) {
  const double sg = std::copysign(1.0, wi * wj + xi * xj + yi * yj + zi * zj);
  const double w = wi + sg * wj, x = xi + sg * xj, y = yi + sg * yj, z = zi + sg * zj;
  const double k = 2.0 / (w * w + x * x + y * y + z * z);
  const double R00 = 1 - k * (y * y + z * z), R01 = k * (x * y - w * z), R02 = k * (x * z + w * y);
  const double R10 = k * (x * y + w * z), R11 = 1 - k * (x * x + z * z), R12 = k * (y * z - w * x);
  const double R20 = k * (x * z - w * y), R21 = k * (y * z + w * x), R22 = 1 - k * (x * x + y * y);
  px = R00 * ax + R01 * ay + R02 * az;
  py = R10 * ax + R11 * ay + R12 * az;
  pz = R20 * ax + R21 * ay + R22 * az;
}

// mu_ij: the harmonic mean of the two shear moduli (0 where both are 0), branch-free.
__attribute__((always_inline)) inline double pair_shear_modulus(double mi, double mj) { return 2 * mi * mj / std::max(mi + mj, 1e-300); }

// With growth at profile value f (grown): the reference vector is U_ij r0 for the strain, the
// weight that of the reference distance |r0|.
inline void pair_kinematics(const Model& m, const State& s, std::size_t i, std::size_t j, Pair& p, bool grown = false, double f = 0) {
  p.r[0] = s.x[j] - s.x[i];
  p.r[1] = s.y[j] - s.y[i];
  p.r[2] = s.z[j] - s.z[i];
  p.r0[0] = m.X[j] - m.X[i];
  p.r0[1] = m.Y[j] - m.Y[i];
  p.r0[2] = m.Z[j] - m.Z[i];
  const double r02 = p.r0[0] * p.r0[0] + p.r0[1] * p.r0[1] + p.r0[2] * p.r0[2];
  p.r0len = std::sqrt(r02);
  p.inv_r0 = 1.0 / p.r0len;
  p.rlen = std::sqrt(p.r[0] * p.r[0] + p.r[1] * p.r[1] + p.r[2] * p.r[2]);
  p.w0 = mps_weight_inv(p.r0len, p.inv_r0, m.support);
  if (grown) {
    double v[3];
    m.growth.rate(i, j, p.r0, v);
    for (int a = 0; a < 3; ++a) p.r0[a] += f * v[a];
    p.r0len = std::sqrt(p.r0[0] * p.r0[0] + p.r0[1] * p.r0[1] + p.r0[2] * p.r0[2]);
    p.inv_r0 = 1.0 / p.r0len;
  }
  mean_rotation_apply(s.qw[i], s.qx[i], s.qy[i], s.qz[i], s.qw[j], s.qx[j], s.qy[j], s.qz[j], p.r0[0], p.r0[1], p.r0[2], p.Rr0[0], p.Rr0[1],
                      p.Rr0[2]);
  for (int a = 0; a < 3; ++a) p.u[a] = p.r[a] - p.Rr0[a];
}

// k_ij = V_ij (4 d mu_ij / n0) w0 / |r0|^2.
inline double pair_stiffness(const Model& m, std::size_t i, std::size_t j, const Pair& p) {
  const double mu = pair_shear_modulus(m.mu_of(i), m.mu_of(j));
  const double V = 0.5 * (m.volume[i] + m.volume[j]);
  return V * (4 * kD * mu / m.n0) * p.w0 * p.inv_r0 * p.inv_r0;
}

// The force pass a row at a time: the upper pairs of particle i are gathered into a chunk of
// contiguous arrays, the pair terms computed over the chunk in SIMD lanes (the equations of
// pair_kinematics and pair_stiffness, sharing their rotation and modulus helpers, branch-free), then
// scattered. The compute loop is compiled for AVX-512, AVX2 + FMA and the baseline; the build is
// picked at each pass from set_pair_kernel_isa's choice (by default the widest this CPU runs).
constexpr int kChunk = 16;
struct Chunk {
  alignas(64) double rx[kChunk], ry[kChunk], rz[kChunk], ax[kChunk], ay[kChunk], az[kChunk];
  alignas(64) double qw[kChunk], qx[kChunk], qy[kChunk], qz[kChunk], mu[kChunk], vol[kChunk], vp[kChunk];
  alignas(64) double fx[kChunk], fy[kChunk], fz[kChunk], tx[kChunk], ty[kChunk], tz[kChunk];
  // Grown builds: the grown reference vectors U_ij r0 (gx..) and their rate d(U_ij r0)/df (vx..); the
  // force pass returns each pair's dU/df at fixed positions in du.
  alignas(64) double gx[kChunk], gy[kChunk], gz[kChunk], vx[kChunk], vy[kChunk], vz[kChunk], du[kChunk];
};
struct RowConst {
  double qw, qx, qy, qz, mu, vol, vp;  // particle i: orientation, shear modulus, volume, V_i P_i
  double re, ck, cp;                   // support, 4 d / n0, d / n0
};

// Grown: the reference vector a' = U_ij r0 (b.gx..) for the strain, the weight that of |r0|; and
// dU/df = dU/da' . v (v = d a'/df, b.vx..) at fixed positions: with k|u|^2 = s . u and the volumetric
// term's dU/d|a'| = -cpf |r|^2 / |a'|, dU/df = -(s . u + cpf |r|^2) (a' . v) / |a'|^2 - s . (R v).
template <bool Grown>
__attribute__((always_inline)) inline void chunk_forces_body(int m, const RowConst& c, Chunk& b) {
  for (int q = 0; q < m; ++q) {
    double ax = b.ax[q], ay = b.ay[q], az = b.az[q];
    const double rx = b.rx[q], ry = b.ry[q], rz = b.rz[q];
    double inv_r0 = 1.0 / std::sqrt(ax * ax + ay * ay + az * az);
    const double rlen = std::sqrt(rx * rx + ry * ry + rz * rz);
    const double w0 = std::max(0.0, c.re * inv_r0 - 1);  // re/|r0| - 1 inside the support, 0 beyond
    if constexpr (Grown) {
      ax = b.gx[q], ay = b.gy[q], az = b.gz[q];
      inv_r0 = 1.0 / std::sqrt(ax * ax + ay * ay + az * az);
    }
    double px, py, pz;
    mean_rotation_apply(c.qw, c.qx, c.qy, c.qz, b.qw[q], b.qx[q], b.qy[q], b.qz[q], ax, ay, az, px, py, pz);
    const double mu = pair_shear_modulus(c.mu, b.mu[q]);
    const double ks = 0.5 * (c.vol + b.vol[q]) * c.ck * mu * w0 * inv_r0 * inv_r0;
    const double sx = ks * (rx - px), sy = ks * (ry - py), sz = ks * (rz - pz);
    const double cpf = -c.cp * (c.vp + b.vp[q]) * w0 * inv_r0 / rlen;
    b.fx[q] = sx + cpf * rx;
    b.fy[q] = sy + cpf * ry;
    b.fz[q] = sz + cpf * rz;
    b.tx[q] = 0.5 * (py * sz - pz * sy);
    b.ty[q] = 0.5 * (pz * sx - px * sz);
    b.tz[q] = 0.5 * (px * sy - py * sx);
    if constexpr (Grown) {
      double wx, wy, wz;
      mean_rotation_apply(c.qw, c.qx, c.qy, c.qz, b.qw[q], b.qx[q], b.qy[q], b.qz[q], b.vx[q], b.vy[q], b.vz[q], wx, wy, wz);
      const double su = sx * (rx - px) + sy * (ry - py) + sz * (rz - pz);
      const double av = (ax * b.vx[q] + ay * b.vy[q] + az * b.vz[q]) * inv_r0 * inv_r0;
      b.du[q] = -(su + cpf * rlen * rlen) * av - (sx * wx + sy * wy + sz * wz);
    }
  }
}
__attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))) void chunk_forces_avx512(int m, const RowConst& c, Chunk& b) {
  chunk_forces_body<false>(m, c, b);
}
__attribute__((target("avx2,fma"))) void chunk_forces_avx2(int m, const RowConst& c, Chunk& b) { chunk_forces_body<false>(m, c, b); }
void chunk_forces_base(int m, const RowConst& c, Chunk& b) { chunk_forces_body<false>(m, c, b); }
__attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))) void chunk_forces_grown_avx512(int m, const RowConst& c, Chunk& b) {
  chunk_forces_body<true>(m, c, b);
}
__attribute__((target("avx2,fma"))) void chunk_forces_grown_avx2(int m, const RowConst& c, Chunk& b) { chunk_forces_body<true>(m, c, b); }
void chunk_forces_grown_base(int m, const RowConst& c, Chunk& b) { chunk_forces_body<true>(m, c, b); }

// The volumetric strain's pair term w0 (|r| - |r0|) / |r0| over a chunk (r in rx.., r0 in ax..,
// the result in fx).
template <bool Grown>
__attribute__((always_inline)) inline void chunk_strain_body(int m, const RowConst& c, Chunk& b) {
  for (int q = 0; q < m; ++q) {
    const double ax = b.ax[q], ay = b.ay[q], az = b.az[q], rx = b.rx[q], ry = b.ry[q], rz = b.rz[q];
    const double r0 = std::sqrt(ax * ax + ay * ay + az * az), inv_r0 = 1.0 / r0;
    const double r = std::sqrt(rx * rx + ry * ry + rz * rz);
    if constexpr (Grown)
      b.fx[q] = std::max(0.0, c.re * inv_r0 - 1) * (r / std::sqrt(b.gx[q] * b.gx[q] + b.gy[q] * b.gy[q] + b.gz[q] * b.gz[q]) - 1);
    else b.fx[q] = std::max(0.0, c.re * inv_r0 - 1) * (r * inv_r0 - 1);
  }
}
__attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))) void chunk_strain_avx512(int m, const RowConst& c, Chunk& b) {
  chunk_strain_body<false>(m, c, b);
}
__attribute__((target("avx2,fma"))) void chunk_strain_avx2(int m, const RowConst& c, Chunk& b) { chunk_strain_body<false>(m, c, b); }
void chunk_strain_base(int m, const RowConst& c, Chunk& b) { chunk_strain_body<false>(m, c, b); }
__attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma"))) void chunk_strain_grown_avx512(int m, const RowConst& c, Chunk& b) {
  chunk_strain_body<true>(m, c, b);
}
__attribute__((target("avx2,fma"))) void chunk_strain_grown_avx2(int m, const RowConst& c, Chunk& b) { chunk_strain_body<true>(m, c, b); }
void chunk_strain_grown_base(int m, const RowConst& c, Chunk& b) { chunk_strain_body<true>(m, c, b); }

using ChunkKernel = void (*)(int, const RowConst&, Chunk&);
enum class Isa { base, avx2, avx512 };
std::string pair_kernel_isa_name(Isa i) { return i == Isa::avx512 ? "avx512" : i == Isa::avx2 ? "avx2" : "base"; }
Isa widest_isa() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl")) return Isa::avx512;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Isa::avx2;
  return Isa::base;
}
std::atomic<Isa>& isa_in_use() {
  static std::atomic<Isa> isa{widest_isa()};
  return isa;
}
// The build of a chunk kernel chosen by set_pair_kernel_isa (by default the widest this CPU runs).
ChunkKernel pick(ChunkKernel avx512, ChunkKernel avx2, ChunkKernel base) {
  switch (isa_in_use().load(std::memory_order_relaxed)) {
    case Isa::avx512: return avx512;
    case Isa::avx2: return avx2;
    default: return base;
  }
}
// The grown reference vectors U_ij r0 and their rates (D_i + D_j) / 2 r0 of the upper pairs [q, q +
// len) of row i, at profile value f (after gather_r, whose r0 they read).
inline void gather_growth(const Model& m, std::size_t i, std::uint64_t q, int len, double f, Chunk& b) {
  for (int l = 0; l < len; ++l) {
    const double r0[3] = {b.ax[l], b.ay[l], b.az[l]};
    double v[3];
    m.growth.rate(i, m.pairs.index[q + std::uint64_t(l)], r0, v);
    b.vx[l] = v[0], b.vy[l] = v[1], b.vz[l] = v[2];
    b.gx[l] = r0[0] + f * v[0], b.gy[l] = r0[1] + f * v[1], b.gz[l] = r0[2] + f * v[2];
  }
}
// Gathers the upper pairs [q, q + len) of row i into b: r = x_j - x_i, r0 = X_j - X_i.
inline void gather_r(const Model& m, const State& s, std::size_t i, std::uint64_t q, int len, Chunk& b) {
  for (int l = 0; l < len; ++l) {
    const std::size_t j = m.pairs.index[q + std::uint64_t(l)];
    b.rx[l] = s.x[j] - s.x[i];
    b.ry[l] = s.y[j] - s.y[i];
    b.rz[l] = s.z[j] - s.z[i];
    b.ax[l] = m.X[j] - m.X[i];
    b.ay[l] = m.Y[j] - m.Y[i];
    b.az[l] = m.Z[j] - m.Z[i];
  }
}

}  // namespace

void set_pair_kernel_isa(const std::string& name) {
  const Isa widest = widest_isa();
  Isa want;
  if (name == "auto") want = widest;
  else if (name == "avx512") want = Isa::avx512;
  else if (name == "avx2") want = Isa::avx2;
  else if (name == "base") want = Isa::base;
  else throw UsageError("pair kernel build '" + name + "': unknown (known: auto, avx512, avx2, base)");
  if (int(want) > int(widest))
    throw UsageError("pair kernel build '" + name + "': this CPU runs at most '" + pair_kernel_isa_name(widest) + "'");
  isa_in_use().store(want);
}

std::string pair_kernel_isa() { return pair_kernel_isa_name(isa_in_use().load()); }
int pair_kernel_isa_level() { return int(isa_in_use().load(std::memory_order_relaxed)); }

void MpsSong::setup(const Model& m) {
  m_ = &m;
  eps_.assign(m.n, 0);
  pairs_.build(m.pairs, omp_get_max_threads());
}

double MpsSong::omega_max(const Model& m) const { return std::max(std::sqrt(24.0) * m.max_c_s(), 1.05 * m.max_c_p()) / m.dl; }

void MpsSong::volumetric_strain(const State& s) {
  const Model& m = *m_;
  // The pair term w0 (|r| - |r0|) / |r0| is symmetric: once per pair, to both ends.
  std::fill(eps_.begin(), eps_.end(), 0.0);
  const bool grown = m.growth.on();
  const double gf = grown ? m.growth.profile.factor(s.t) : 0.0;
  const ChunkKernel chunk_strain = grown ? pick(chunk_strain_grown_avx512, chunk_strain_grown_avx2, chunk_strain_grown_base)
                                         : pick(chunk_strain_avx512, chunk_strain_avx2, chunk_strain_base);
  pairs_.run_rows([&](std::size_t i, std::uint64_t q0, std::uint64_t q1) {
    Chunk b;
    RowConst c{};
    c.re = m.support;
    double ei = 0;
    for (auto q = q0; q < q1; q += kChunk) {
      const int len = int(std::min<std::uint64_t>(kChunk, q1 - q));
      gather_r(m, s, i, q, len, b);
      if (grown) gather_growth(m, i, q, len, gf, b);
      chunk_strain(len, c, b);
      for (int l = 0; l < len; ++l) {
        ei += b.fx[l];
        eps_[m.pairs.index[q + std::uint64_t(l)]] += b.fx[l];
      }
    }
    eps_[i] += ei;
  });
  // (P_i = -lambda_i eps_i is formed where it is used: no array of its own.)
  for_each_particle(m.n, [&](std::size_t i) { eps_[i] *= kD / m.n0; });
}

void MpsSong::forces(const State& s, Forces& f) {
  const Model& m = *m_;
  volumetric_strain(s);
  const bool grown = m.growth.on();
  const double gf = grown ? m.growth.profile.factor(s.t) : 0.0;
  f.zero();
  if (grown) dudf_.assign(m.n, 0.0);
  // Once per pair: (j, i) has r, r0 and u of opposite sign and the same qbar, k and pressure
  // factor, so f_j gets -f_ij, and T_j the same torque as T_i.
  const ChunkKernel chunk_forces = grown ? pick(chunk_forces_grown_avx512, chunk_forces_grown_avx2, chunk_forces_grown_base)
                                         : pick(chunk_forces_avx512, chunk_forces_avx2, chunk_forces_base);
  pairs_.run_rows([&](std::size_t i, std::uint64_t q0, std::uint64_t q1) {
    Chunk b;
    const RowConst c{s.qw[i],   s.qx[i],       s.qy[i],  s.qz[i], m.mu_of(i), m.volume[i], -m.volume[i] * m.lam_of(i) * eps_[i],
                     m.support, 4 * kD / m.n0, kD / m.n0};
    double fi[6] = {0, 0, 0, 0, 0, 0};
    for (auto q = q0; q < q1; q += kChunk) {
      const int len = int(std::min<std::uint64_t>(kChunk, q1 - q));
      gather_r(m, s, i, q, len, b);
      if (grown) gather_growth(m, i, q, len, gf, b);
      for (int l = 0; l < len; ++l) {
        const std::size_t j = m.pairs.index[q + std::uint64_t(l)];
        b.qw[l] = s.qw[j];
        b.qx[l] = s.qx[j];
        b.qy[l] = s.qy[j];
        b.qz[l] = s.qz[j];
        const auto& mc = m.constants[m.mat[j]];
        b.mu[l] = mc.mu;
        b.vol[l] = m.volume[j];
        b.vp[l] = -m.volume[j] * mc.lam * eps_[j];
      }
      chunk_forces(len, c, b);
      if (grown)
        for (int l = 0; l < len; ++l) dudf_[i] += b.du[l];
      // (j, i) has the opposite force and the same torque.
      for (int l = 0; l < len; ++l) {
        const std::size_t j = m.pairs.index[q + std::uint64_t(l)];
        fi[0] += b.fx[l];
        fi[1] += b.fy[l];
        fi[2] += b.fz[l];
        fi[3] += b.tx[l];
        fi[4] += b.ty[l];
        fi[5] += b.tz[l];
        f.fx[j] -= b.fx[l];
        f.fy[j] -= b.fy[l];
        f.fz[j] -= b.fz[l];
        f.tx[j] += b.tx[l];
        f.ty[j] += b.ty[l];
        f.tz[j] += b.tz[l];
      }
    }
    f.fx[i] += fi[0];
    f.fy[i] += fi[1];
    f.fz[i] += fi[2];
    f.tx[i] += fi[3];
    f.ty[i] += fi[4];
    f.tz[i] += fi[5];
  });
  growth_dudf_ = grown ? sum_over_particles(m.n, [&](std::size_t i) { return dudf_[i]; }) : 0.0;
}

double MpsSong::strain_energy(const State& s) {
  const Model& m = *m_;
  volumetric_strain(s);
  const bool grown = m.growth.on();
  const double gf = grown ? m.growth.profile.factor(s.t) : 0.0;
  return sum_over_particles(m.n, [&](std::size_t i) {
    double e = 0.5 * m.volume[i] * m.lam_of(i) * eps_[i] * eps_[i];
    for (auto q = m.pairs.start[i]; q < m.pairs.start[i + 1]; ++q) {
      Pair p;
      pair_kinematics(m, s, i, m.pairs.index[q], p, grown, gf);
      const double k = pair_stiffness(m, i, m.pairs.index[q], p);
      e += 0.5 * k * (p.u[0] * p.u[0] + p.u[1] * p.u[1] + p.u[2] * p.u[2]);
    }
    return e;
  });
}

void MpsSong::stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) {
  const Model& m = *m_;
  volumetric_strain(s);
  const bool grown = m.growth.on();
  const double gf = grown ? m.growth.profile.factor(s.t) : 0.0;
  pressure.resize(m.n);
  von_mises.resize(m.n);
  // Strain tensor eps_i = sym[(d/n0) sum_j w0 u_ij (x) r0_ij / |r0_ij|^2] (solver.md 1.3 item 4),
  // stress sigma = lambda tr(eps) I + 2 mu eps. The pair (j, i) has u and r0 of opposite sign, so
  // the same term: once per pair, to both ends (the six components xx, yy, zz, xy, xz, yz).
  std::vector<double> sym(6 * m.n, 0.0);
  pairs_.run_rows([&](std::size_t i, std::uint64_t q0, std::uint64_t q1) {
    for (auto q = q0; q < q1; ++q) {
      const std::size_t j = m.pairs.index[q];
      Pair p;
      pair_kinematics(m, s, i, j, p, grown, gf);
      const double c = (kD / m.n0) * p.w0 * p.inv_r0 * p.inv_r0;
      const double t[6] = {c * p.u[0] * p.r0[0],
                           c * p.u[1] * p.r0[1],
                           c * p.u[2] * p.r0[2],
                           0.5 * c * (p.u[0] * p.r0[1] + p.u[1] * p.r0[0]),
                           0.5 * c * (p.u[0] * p.r0[2] + p.u[2] * p.r0[0]),
                           0.5 * c * (p.u[1] * p.r0[2] + p.u[2] * p.r0[1])};
      for (int a = 0; a < 6; ++a) {
        sym[6 * i + std::size_t(a)] += t[a];
        sym[6 * j + std::size_t(a)] += t[a];
      }
    }
  });
  for_each_particle(m.n, [&](std::size_t i) {
    const double* e = &sym[6 * i];
    const double tr = eps_[i];  // volumetric strain from the rotation-invariant pair form
    const double two_mu = 2 * m.mu_of(i);
    const double sig[6] = {two_mu * e[0] + m.lam_of(i) * tr,
                           two_mu * e[1] + m.lam_of(i) * tr,
                           two_mu * e[2] + m.lam_of(i) * tr,
                           two_mu * e[3],
                           two_mu * e[4],
                           two_mu * e[5]};
    const double mean = (sig[0] + sig[1] + sig[2]) / 3;
    const double d0 = sig[0] - mean, d1 = sig[1] - mean, d2 = sig[2] - mean;
    const double j2 = d0 * d0 + d1 * d1 + d2 * d2 + 2 * (sig[3] * sig[3] + sig[4] * sig[4] + sig[5] * sig[5]);
    pressure[i] = -m.lam_of(i) * eps_[i];
    von_mises[i] = std::sqrt(1.5 * j2);
  });
}

}  // namespace lungmps::solver
