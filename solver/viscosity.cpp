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
// velocity, converges in a few iterations. The three velocity components share one matrix (the
// coefficients dt c_ij stored along the reference neighbour list, no index array of its own) and
// one pass over it per iteration: the three CGs run side by side. A prescribed component is held
// at zero in every CG vector, which drops its row and column (the masked operator is still SPD).
// Dot products are summed per thread in a fixed order, so results are bit-identical run to run.
struct Viscosity::Solver {
  std::vector<double> offdiag;  // dt c_ij, along m.nb
  std::vector<double> diag;     // m_i + dt sum_j c_ij
};

namespace {

// Per-thread partial sums of three dot products, added in thread order (deterministic).
template <typename Kernel>
std::array<double, 3> sum3(std::size_t n, Kernel&& k) {
  const int nt = omp_get_max_threads();
  std::vector<std::array<double, 3>> part(std::size_t(nt), {0, 0, 0});
#pragma omp parallel
  {
    std::array<double, 3> p = {0, 0, 0};
#pragma omp for schedule(static)
    for (long i = 0; i < long(n); ++i) k(std::size_t(i), p);
    part[std::size_t(omp_get_thread_num())] = p;
  }
  std::array<double, 3> s = {0, 0, 0};
  for (const auto& p : part)
    for (int c = 0; c < 3; ++c) s[std::size_t(c)] += p[std::size_t(c)];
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

void Viscosity::implicit_update(State& s, double dt) {
  const Model& m = m_;
  const std::size_t n = m.n;
  if (!solver_ || dt != solver_dt_) {
    solver_ = std::make_shared<Solver>();
    solver_->offdiag.resize(m.nb.index.size());
    solver_->diag.resize(n);
    for_each_particle(n, [&](std::size_t i) {
      double d = m.mass[i];
      for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
        const double c = dt * coefficient(i, m.nb.index[q]);
        solver_->offdiag[q] = c;
        d += c;
      }
      solver_->diag[i] = d;
    });
    solver_dt_ = dt;
  }
  const auto& od = solver_->offdiag;
  const auto& dg = solver_->diag;
  auto free_c = [&](std::size_t i, int c) { return !(m.fixed_mask[i] & (1u << c)); };
  // Component-interleaved vectors (x, y, z per particle): one pass reads a neighbour's three.
  std::vector<double> v(3 * n), r(3 * n), z(3 * n), p(3 * n), ap(3 * n);
  const std::vector<double>* comp[3] = {&s.vx, &s.vy, &s.vz};
  // Warm start: v* plus the last step's change (the loading changes slowly from step to step).
  const bool warm = prev_dv_.size() == 3 * n;
  for_each_particle(n, [&](std::size_t i) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c);
      v[k] = free_c(i, c) ? (*comp[c])[i] + (warm ? prev_dv_[k] : 0.0) : 0.0;
    }
  });
  // y = A x on the free components (x is zero on the prescribed ones). A gather (each row summed in
  // registers) beats the once-per-pair scatter here (PairLoop): measured 2.8-3.4 s against 4.1 s for
  // 106 steps of sample_ct at 5 mm; the scatter's writes to the neighbour rows cost more than the
  // halved reads save.
  auto apply = [&](const std::vector<double>& x, std::vector<double>& y) {
    for_each_particle(n, [&](std::size_t i) {
      double sx = 0, sy = 0, sz = 0;
      for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
        const std::size_t j = 3 * std::size_t(m.nb.index[q]);
        const double c = od[q];
        sx += c * x[j];
        sy += c * x[j + 1];
        sz += c * x[j + 2];
      }
      const double s3[3] = {sx, sy, sz};
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        y[k] = free_c(i, c) ? dg[i] * x[k] - s3[c] : 0.0;
      }
    });
  };
  // Right-hand side b = M v* on the free components.
  auto rhs = [&](std::size_t i, int c) { return free_c(i, c) ? m.mass[i] * (*comp[c])[i] : 0.0; };
  auto norm2 = [&](const std::vector<double>& x) {
    return sum3(n, [&](std::size_t i, std::array<double, 3>& acc) {
      for (int c = 0; c < 3; ++c) acc[std::size_t(c)] += x[3 * i + std::size_t(c)] * x[3 * i + std::size_t(c)];
    });
  };
  // r = b - A v, z = D^-1 r, p = z.
  apply(v, ap);
  auto rz = sum3(n, [&](std::size_t i, std::array<double, 3>& acc) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c);
      r[k] = rhs(i, c) - ap[k];
      z[k] = r[k] / dg[i];
      p[k] = z[k];
      acc[std::size_t(c)] += r[k] * z[k];
    }
  });
  const auto bb = sum3(n, [&](std::size_t i, std::array<double, 3>& acc) {
    for (int c = 0; c < 3; ++c) acc[std::size_t(c)] += rhs(i, c) * rhs(i, c);
  });
  const double tol2 = 1e-12;  // relative residual 1e-6
  std::array<bool, 3> done;
  auto converged = [&](const std::array<double, 3>& rr) {
    bool all = true;
    for (int c = 0; c < 3; ++c) {
      done[std::size_t(c)] = rr[std::size_t(c)] <= tol2 * std::max(bb[std::size_t(c)], 1e-300);
      all = all && done[std::size_t(c)];
    }
    return all;
  };
  auto rr = norm2(r);
  int it = 0;
  const int max_it = 1000;
  for (; it < max_it && !converged(rr); ++it) {
    apply(p, ap);
    const auto pap = sum3(n, [&](std::size_t i, std::array<double, 3>& acc) {
      for (int c = 0; c < 3; ++c) acc[std::size_t(c)] += p[3 * i + std::size_t(c)] * ap[3 * i + std::size_t(c)];
    });
    std::array<double, 3> alpha;
    for (int c = 0; c < 3; ++c)
      alpha[std::size_t(c)] = done[std::size_t(c)] || pap[std::size_t(c)] <= 0 ? 0.0 : rz[std::size_t(c)] / pap[std::size_t(c)];
    const auto rz_new = sum3(n, [&](std::size_t i, std::array<double, 3>& acc) {
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        v[k] += alpha[std::size_t(c)] * p[k];
        r[k] -= alpha[std::size_t(c)] * ap[k];
        z[k] = r[k] / dg[i];
        acc[std::size_t(c)] += r[k] * z[k];
      }
    });
    for_each_particle(n, [&](std::size_t i) {
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        const double beta = rz[std::size_t(c)] > 0 ? rz_new[std::size_t(c)] / rz[std::size_t(c)] : 0.0;
        p[k] = z[k] + beta * p[k];
      }
    });
    rz = rz_new;
    rr = norm2(r);
  }
  if (!converged(rr) || !std::isfinite(rr[0] + rr[1] + rr[2]))
    throw NumericalError("viscosity: the implicit velocity solve did not converge in " + std::to_string(max_it) +
                         " iterations (relative residual " + std::to_string(std::sqrt(std::max({rr[0] / bb[0], rr[1] / bb[1], rr[2] / bb[2]}))) + ")");
  last_iterations_ = it;
  total_iterations_ += it;
  ++updates_;
  std::vector<double>* out[3] = {&s.vx, &s.vy, &s.vz};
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
