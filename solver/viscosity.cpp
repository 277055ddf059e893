#include "solver/viscosity.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "particles/error.hpp"

namespace lungmps::solver {

namespace {
constexpr double kD = 3.0;
}  // namespace

// (M - dt C) is symmetric positive definite and well conditioned (its condition number is about
// 1 + dt nu |L|), so a Jacobi-preconditioned conjugate gradient, warm-started from the explicit
// velocity plus the change extrapolated from the last two steps, converges in a few iterations
// (3.2 per step on the seed scene to the default relative residual of 1e-3, the scene's
// integrator.viscosity_tolerance: the displacement field then differs from a 1e-6 solve's by at most
// 0.6 um of 24 mm, where halving dt moves it by 134 um). The three velocity components share one matrix (the
// coefficients dt c_ij stored along the reference neighbour list, no index array of its own) and
// one pass over it per iteration: the three CGs run side by side. A prescribed component is held
// at zero in every CG vector, which drops its row and column (the masked operator is still SPD).
// Dot products are summed per thread in a fixed order, so results are bit-identical run to run.
struct Viscosity::Solver {
  std::vector<float> offdiag;    // dt c_ij, along m.nb (single precision: 4 bytes per neighbour, not 8)
  std::vector<double> diag;      // m_i + dt sum_j c_ij
  std::vector<double> inv_diag;  // 1 / diag (the Jacobi preconditioner)
  std::vector<double> v, r, p, ap;  // CG vectors, kept from step to step (no allocation per step)
};

namespace {

// Per-thread partial sums of N dot products, added in thread order (deterministic).
template <std::size_t N, typename Kernel>
std::array<double, N> sums(std::size_t n, Kernel&& k) {
  const int nt = omp_get_max_threads();
  std::vector<std::array<double, N>> part(static_cast<std::size_t>(nt), std::array<double, N>{});
#pragma omp parallel
  {
    std::array<double, N> p{};
#pragma omp for schedule(static)
    for (long i = 0; i < long(n); ++i) k(std::size_t(i), p);
    part[std::size_t(omp_get_thread_num())] = p;
  }
  std::array<double, N> s{};
  for (const auto& p : part)
    for (std::size_t c = 0; c < N; ++c) s[c] += p[c];
  return s;
}

}  // namespace

double Viscosity::coefficient(std::size_t i, std::size_t j) const {
  const double dx = m_.X[j] - m_.X[i], dy = m_.Y[j] - m_.Y[i], dz = m_.Z[j] - m_.Z[i];
  const double w = mps_weight(std::sqrt(dx * dx + dy * dy + dz * dz), m_.support);
  return (2 * kD * 2 / (moment_[i] + moment_[j])) * 0.5 * (m_.eta[i] + m_.eta[j]) * 0.5 * (m_.volume[i] + m_.volume[j]) * w;
}

Viscosity::Viscosity(const Model& m) : m_(m) {
  // S_i = sum_j w0 |r0|^2: lambda0 n0 in the interior, smaller near a surface, where the pair
  // mean 2 / (S_i + S_j) keeps the Laplacian consistent (a half or quarter neighbourhood keeps
  // isotropic second moments) and the matrix symmetric.
  moment_.resize(m.n);
  for (std::size_t i = 0; i < m.n; ++i) {
    double s2 = 0;
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
      const std::size_t j = m.nb.index[q];
      const double dx = m.X[j] - m.X[i], dy = m.Y[j] - m.Y[i], dz = m.Z[j] - m.Z[i];
      const double r2 = dx * dx + dy * dy + dz * dz;
      s2 += mps_weight(std::sqrt(r2), m.support) * r2;
    }
    moment_[i] = s2 > 0 ? s2 : m.lambda0 * m.n0;
  }
  // Gershgorin bound of M^-1 C: 2 sum_j c_ij / m_i.
  double r = 0;
  for (std::size_t i = 0; i < m.n; ++i) {
    double s = 0;
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) s += coefficient(i, m.nb.index[q]);
    r = std::max(r, 2 * s / m.mass[i]);
  }
  max_rate_ = r;
}

double Viscosity::add_forces(const State& s, Forces& f) const {
  const Model& m = m_;
  double p = sum_over_particles(m.n, [&](std::size_t i) {
    double ax = 0, ay = 0, az = 0;
    for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
      const std::size_t j = m.nb.index[q];
      const double c = coefficient(i, j);
      ax += c * (s.vx[j] - s.vx[i]);
      ay += c * (s.vy[j] - s.vy[i]);
      az += c * (s.vz[j] - s.vz[i]);
    }
    f.fx[i] += ax;
    f.fy[i] += ay;
    f.fz[i] += az;
    return ax * s.vx[i] + ay * s.vy[i] + az * s.vz[i];
  });
  return p;
}

void Viscosity::implicit_update(State& s, double dt, double tolerance) {
  const Model& m = m_;
  const std::size_t n = m.n;
  if (!solver_ || dt != solver_dt_) {
    solver_ = std::make_shared<Solver>();
    solver_->offdiag.resize(m.nb.index.size());
    solver_->diag.resize(n);
    for_each_particle(n, [&](std::size_t i) {
      double d = m.mass[i];
      for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
        const float c = float(dt * coefficient(i, m.nb.index[q]));
        solver_->offdiag[q] = c;
        d += double(c);
      }
      solver_->diag[i] = d;
    });
    solver_->inv_diag.resize(n);
    for (std::size_t i = 0; i < n; ++i) solver_->inv_diag[i] = 1.0 / solver_->diag[i];
    solver_dt_ = dt;
  }
  const auto& od = solver_->offdiag;
  const auto& dg = solver_->diag;
  const auto& inv_dg = solver_->inv_diag;
  auto free_c = [&](std::size_t i, int c) { return !(m.fixed_mask[i] & (1u << c)); };
  // Component-interleaved vectors (x, y, z per particle): one pass reads a neighbour's three.
  auto& v = solver_->v;
  auto& r = solver_->r;
  auto& p = solver_->p;
  auto& ap = solver_->ap;
  for (auto* x : {&v, &r, &p, &ap}) x->resize(3 * n);
  const std::vector<double>* comp[3] = {&s.vx, &s.vy, &s.vz};
  // Warm start: v* plus the change extrapolated from the last two steps' (the loading changes
  // smoothly from step to step): 7.8 -> 5.7 iterations per step on the seed scene, against the
  // last change alone.
  const bool warm = prev_dv_.size() == 3 * n, warm2 = warm && prev2_dv_.size() == 3 * n;
  for_each_particle(n, [&](std::size_t i) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c);
      const double g = warm2 ? 2 * prev_dv_[k] - prev2_dv_[k] : warm ? prev_dv_[k] : 0.0;
      v[k] = free_c(i, c) ? (*comp[c])[i] + g : 0.0;
    }
  });
  // y = A x on the free components (x is zero on the prescribed ones), and the three dot products
  // x . y in the same pass. A gather (each row summed in registers) beats the once-per-pair scatter
  // here (PairLoop): measured 2.8-3.4 s against 4.1 s for 106 steps of sample_ct at 5 mm; the
  // scatter's writes to the neighbour rows cost more than the halved reads save.
  auto apply_dot = [&](const std::vector<double>& x, std::vector<double>& y) {
    return sums<3>(n, [&](std::size_t i, std::array<double, 3>& acc) {
      double sx = 0, sy = 0, sz = 0;
      for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
        const std::size_t j = 3 * std::size_t(m.nb.index[q]);
        const double c = double(od[q]);
        sx += c * x[j];
        sy += c * x[j + 1];
        sz += c * x[j + 2];
      }
      const double s3[3] = {sx, sy, sz};
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        y[k] = free_c(i, c) ? dg[i] * x[k] - s3[c] : 0.0;
        acc[std::size_t(c)] += x[k] * y[k];
      }
    });
  };
  // Right-hand side b = M v* on the free components.
  auto rhs = [&](std::size_t i, int c) { return free_c(i, c) ? m.mass[i] * (*comp[c])[i] : 0.0; };
  // r = b - A v, p = D^-1 r; sums: r.z (3), r.r (3), b.b (3).
  apply_dot(v, ap);
  const auto start = sums<9>(n, [&](std::size_t i, std::array<double, 9>& acc) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c), cc = std::size_t(c);
      const double b = rhs(i, c);
      r[k] = b - ap[k];
      p[k] = r[k] * inv_dg[i];
      acc[cc] += r[k] * p[k];
      acc[3 + cc] += r[k] * r[k];
      acc[6 + cc] += b * b;
    }
  });
  std::array<double, 3> rz, rr, bb;
  for (std::size_t c = 0; c < 3; ++c) {
    rz[c] = start[c];
    rr[c] = start[3 + c];
    bb[c] = start[6 + c];
  }
  const double tol2 = tolerance * tolerance;
  std::array<bool, 3> done;
  auto converged = [&](const std::array<double, 3>& x) {
    bool all = true;
    for (int c = 0; c < 3; ++c) {
      done[std::size_t(c)] = x[std::size_t(c)] <= tol2 * std::max(bb[std::size_t(c)], 1e-300);
      all = all && done[std::size_t(c)];
    }
    return all;
  };
  int it = 0;
  const int max_it = 1000;
  // Three passes per iteration: A p with p . A p; v, r and the sums r . z, r . r; p = z + beta p
  // (z = D^-1 r recomputed rather than stored).
  for (; it < max_it && !converged(rr); ++it) {
    const auto pap = apply_dot(p, ap);
    std::array<double, 3> alpha;
    for (int c = 0; c < 3; ++c)
      alpha[std::size_t(c)] = done[std::size_t(c)] || pap[std::size_t(c)] <= 0 ? 0.0 : rz[std::size_t(c)] / pap[std::size_t(c)];
    const auto upd = sums<6>(n, [&](std::size_t i, std::array<double, 6>& acc) {
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c), cc = std::size_t(c);
        v[k] += alpha[cc] * p[k];
        r[k] -= alpha[cc] * ap[k];
        acc[cc] += r[k] * r[k] * inv_dg[i];
        acc[3 + cc] += r[k] * r[k];
      }
    });
    std::array<double, 3> beta;
    for (std::size_t c = 0; c < 3; ++c) {
      beta[c] = rz[c] > 0 ? upd[c] / rz[c] : 0.0;
      rz[c] = upd[c];
      rr[c] = upd[3 + c];
    }
    for_each_particle(n, [&](std::size_t i) {
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        p[k] = r[k] * inv_dg[i] + beta[std::size_t(c)] * p[k];
      }
    });
  }
  if (!converged(rr) || !std::isfinite(rr[0] + rr[1] + rr[2]))
    throw NumericalError("viscosity: the implicit velocity solve did not converge in " + std::to_string(max_it) +
                         " iterations (relative residual " + std::to_string(std::sqrt(std::max({rr[0] / bb[0], rr[1] / bb[1], rr[2] / bb[2]}))) + ")");
  last_iterations_ = it;
  total_iterations_ += it;
  ++updates_;
  std::vector<double>* out[3] = {&s.vx, &s.vy, &s.vz};
  prev2_dv_.swap(prev_dv_);  // the last change becomes the one before
  prev_dv_.resize(3 * n);
  last_dissipation_ = sum_over_particles(n, [&](std::size_t i) {
    double d = 0;
    for (int c = 0; c < 3; ++c) {
      const double old = (*out[c])[i], nv = v[3 * i + std::size_t(c)];
      prev_dv_[3 * i + std::size_t(c)] = free_c(i, c) ? nv - old : 0.0;
      // Dissipated energy of this step: (M v_old - M v_new) . v_new
      if (free_c(i, c)) d += m.mass[i] * (old - nv) * nv;
      (*out[c])[i] = nv;
    }
    return d;
  });
}

}  // namespace lungmps::solver
