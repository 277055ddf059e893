#include "solver/mps_song.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>

namespace lungmps::solver {

namespace {
constexpr double kD = 3.0;

// Per-pair kinematics shared by the force, energy and stress kernels. Written for the force pass,
// which runs it once per pair per step: two square roots and two divisions (1/|r0| serves the
// weight re/|r0| - 1 and 1/|r0|^2; the mean rotation's matrix is built from the unnormalised
// quaternion sum with the factor 2/|q|^2 instead of normalising it).
struct Pair {
  double r[3], r0[3], Rr0[3], u[3];
  double rlen, r0len, inv_r0, w0;
};

inline void pair_kinematics(const Model& m, const State& s, std::size_t i, std::size_t j, Pair& p) {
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
  // Sign-aligned quaternion average (q and -q are the same rotation; spec 1.3 item 8):
  // q = q_i + sign q_j, R(q / |q|) = I + (2 / |q|^2) [the quadratic terms of q].
  const double dot = s.qw[i] * s.qw[j] + s.qx[i] * s.qx[j] + s.qy[i] * s.qy[j] + s.qz[i] * s.qz[j];
  const double sg = dot < 0 ? -1.0 : 1.0;
  const double w = s.qw[i] + sg * s.qw[j], x = s.qx[i] + sg * s.qx[j], y = s.qy[i] + sg * s.qy[j], z = s.qz[i] + sg * s.qz[j];
  const double k = 2.0 / (w * w + x * x + y * y + z * z);
  const double R[9] = {1 - k * (y * y + z * z), k * (x * y - w * z),     k * (x * z + w * y),
                       k * (x * y + w * z),     1 - k * (x * x + z * z), k * (y * z - w * x),
                       k * (x * z - w * y),     k * (y * z + w * x),     1 - k * (x * x + y * y)};
  for (int a = 0; a < 3; ++a) {
    p.Rr0[a] = R[3 * a] * p.r0[0] + R[3 * a + 1] * p.r0[1] + R[3 * a + 2] * p.r0[2];
    p.u[a] = p.r[a] - p.Rr0[a];
  }
}

// k_ij = V_ij (4 d mu_ij / n0) w0 / |r0|^2 with mu_ij the harmonic mean (mu_i itself inside one
// material: no division).
inline double pair_stiffness(const Model& m, std::size_t i, std::size_t j, const Pair& p) {
  const double mi = m.mu[i], mj = m.mu[j];
  const double mu = mi == mj ? mi : (mi + mj > 0 ? 2 * mi * mj / (mi + mj) : 0.0);
  const double V = 0.5 * (m.volume[i] + m.volume[j]);
  return V * (4 * kD * mu / m.n0) * p.w0 * p.inv_r0 * p.inv_r0;
}

}  // namespace

void MpsSong::setup(const Model& m) {
  m_ = &m;
  eps_.assign(m.n, 0);
  pres_.assign(m.n, 0);
  pairs_.build(m.nb, omp_get_max_threads());
}

double MpsSong::omega_max(const Model& m) const {
  double w = 0;
  for (const auto& mt : m.materials) w = std::max(w, std::max(std::sqrt(24.0) * mt.c_s(), 1.05 * mt.c_p()));
  return w / m.dl;
}

void MpsSong::volumetric_strain(const State& s) {
  const Model& m = *m_;
  // The pair term w0 (|r| - |r0|) / |r0| is symmetric: once per pair, to both ends.
  std::fill(eps_.begin(), eps_.end(), 0.0);
  pairs_.run([&](std::size_t i, std::size_t j) {
    const double rx = s.x[j] - s.x[i], ry = s.y[j] - s.y[i], rz = s.z[j] - s.z[i];
    const double ax = m.X[j] - m.X[i], ay = m.Y[j] - m.Y[i], az = m.Z[j] - m.Z[i];
    const double r = std::sqrt(rx * rx + ry * ry + rz * rz), r0 = std::sqrt(ax * ax + ay * ay + az * az);
    const double inv_r0 = 1.0 / r0;
    const double w0 = mps_weight_inv(r0, inv_r0, m.support);
    const double e = w0 * (r * inv_r0 - 1);
    eps_[i] += e;
    eps_[j] += e;
  });
  for_each_particle(m.n, [&](std::size_t i) {
    eps_[i] *= kD / m.n0;
    pres_[i] = -m.lam[i] * eps_[i];
  });
}

void MpsSong::forces(const State& s, Forces& f) {
  const Model& m = *m_;
  volumetric_strain(s);
  f.zero();
  // Once per pair: (j, i) has r, r0 and u of opposite sign and the same qbar, k and pressure
  // factor, so f_j gets -f_ij, and T_j the same torque as T_i.
  pairs_.run([&](std::size_t i, std::size_t j) {
    Pair p;
    pair_kinematics(m, s, i, j, p);
    const double k = pair_stiffness(m, i, j, p);
    const double fs[3] = {k * p.u[0], k * p.u[1], k * p.u[2]};
    const double cp = -(kD / m.n0) * (m.volume[i] * pres_[i] + m.volume[j] * pres_[j]) * p.w0 * p.inv_r0 / p.rlen;
    const double fx = fs[0] + cp * p.r[0], fy = fs[1] + cp * p.r[1], fz = fs[2] + cp * p.r[2];
    const double tx = 0.5 * (p.Rr0[1] * fs[2] - p.Rr0[2] * fs[1]);
    const double ty = 0.5 * (p.Rr0[2] * fs[0] - p.Rr0[0] * fs[2]);
    const double tz = 0.5 * (p.Rr0[0] * fs[1] - p.Rr0[1] * fs[0]);
    f.fx[i] += fx;
    f.fy[i] += fy;
    f.fz[i] += fz;
    f.fx[j] -= fx;
    f.fy[j] -= fy;
    f.fz[j] -= fz;
    f.tx[i] += tx;
    f.ty[i] += ty;
    f.tz[i] += tz;
    f.tx[j] += tx;
    f.ty[j] += ty;
    f.tz[j] += tz;
  });
}

double MpsSong::strain_energy(const State& s) {
  const Model& m = *m_;
  volumetric_strain(s);
  return sum_over_particles(m.n, [&](std::size_t i) {
    double e = 0.5 * m.volume[i] * m.lam[i] * eps_[i] * eps_[i];
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
      Pair p;
      pair_kinematics(m, s, i, m.nb.index[q], p);
      const double k = pair_stiffness(m, i, m.nb.index[q], p);
      e += 0.25 * k * (p.u[0] * p.u[0] + p.u[1] * p.u[1] + p.u[2] * p.u[2]);  // each pair seen twice
    }
    return e;
  });
}

void MpsSong::stress_fields(const State& s, std::vector<double>& pressure, std::vector<double>& von_mises) {
  const Model& m = *m_;
  volumetric_strain(s);
  pressure.resize(m.n);
  von_mises.resize(m.n);
  // Strain tensor eps_i = sym[(d/n0) sum_j w0 u_ij (x) r0_ij / |r0_ij|^2] (spec 1.3 item 4),
  // stress sigma = lambda tr(eps) I + 2 mu eps.
  for_each_particle(m.n, [&](std::size_t i) {
    double E[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
      Pair p;
      pair_kinematics(m, s, i, m.nb.index[q], p);
      const double c = (kD / m.n0) * p.w0 * p.inv_r0 * p.inv_r0;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) E[3 * a + b] += c * p.u[a] * p.r0[b];
    }
    double sym[9];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) sym[3 * a + b] = 0.5 * (E[3 * a + b] + E[3 * b + a]);
    const double tr = eps_[i];  // volumetric strain from the rotation-invariant pair form
    double sig[9];
    for (int a = 0; a < 9; ++a) sig[a] = 2 * m.mu[i] * sym[a];
    for (int a = 0; a < 3; ++a) sig[4 * a] += m.lam[i] * tr;
    const double mean = (sig[0] + sig[4] + sig[8]) / 3;
    double j2 = 0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        const double d = sig[3 * a + b] - (a == b ? mean : 0.0);
        j2 += d * d;
      }
    pressure[i] = pres_[i];
    von_mises[i] = std::sqrt(1.5 * j2);
  });
}

}  // namespace lungmps::solver
