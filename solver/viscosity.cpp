#include "solver/viscosity.hpp"

#include <omp.h>

#include <Eigen/Dense>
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
// 0.6 um of 24 mm, where halving dt moves it by 134 um). The CG solves for the velocity change dv
// (v = v* + dv), in the warm-start buffer itself. The three components share one matrix: the
// coefficients dt c_ij stored once per pair along Model::pairs (no index array of their own), and
// one pass over it per iteration, each pair once, gathering into row i and scattering into row j;
// the three CGs run side by side. A prescribed component is held at zero in every CG vector, which
// drops its row and column (the masked operator is still SPD). Dot products are summed per slab in a
// fixed order, so results are bit-identical run to run.
struct Viscosity::Solver {
  std::vector<float> offdiag;  // dt c_ij, along m.pairs (single precision: 4 bytes per pair, not 8)
  std::vector<double> diag;    // m_i + dt sum_j c_ij (its inverse is the Jacobi preconditioner)
  // CG vectors (x, y, z per particle), kept from step to step (no allocation per step). `cy` holds
  // the off-diagonal product sum_j dt c_ij y_j of the last product and is zero between products.
  std::vector<double> r, p, cy;
};

double Viscosity::coefficient(std::size_t i, std::size_t j) const {
  const double dx = m_.X[j] - m_.X[i], dy = m_.Y[j] - m_.Y[i], dz = m_.Z[j] - m_.Z[i];
  const double w = mps_weight(std::sqrt(dx * dx + dy * dy + dz * dz), m_.support);
  return (2 * kD * 2 / (moment_[i] + moment_[j])) * 0.5 * (m_.eta_of(i) + m_.eta_of(j)) * 0.5 * (m_.volume[i] + m_.volume[j]) * w;
}

Viscosity::Viscosity(const Model& m) : m_(m) {
  // S_i = sum_j w0 |r0|^2: lambda0 n0 in the interior, smaller near a surface, where the pair
  // mean 2 / (S_i + S_j) keeps the Laplacian consistent (a half or quarter neighbourhood keeps
  // isotropic second moments) and the matrix symmetric.
  pairs_.build(m.pairs, omp_get_max_threads());
  moment_.assign(m.n, 0.0);
  for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
    const double dx = m.X[j] - m.X[i], dy = m.Y[j] - m.Y[i], dz = m.Z[j] - m.Z[i];
    const double r2 = dx * dx + dy * dy + dz * dz, t = mps_weight(std::sqrt(r2), m.support) * r2;
    moment_[i] += t;
    moment_[j] += t;
  });
  for (auto& s2 : moment_)
    if (!(s2 > 0)) s2 = m.lambda0 * m.n0;
  // Gershgorin bound of M^-1 C: 2 sum_j c_ij / m_i.
  std::vector<double> row(m.n, 0.0);
  for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
    const double c = coefficient(i, j);
    row[i] += c;
    row[j] += c;
  });
  double r = 0;
  for (std::size_t i = 0; i < m.n; ++i) r = std::max(r, 2 * row[i] / m.mass[i]);
  max_rate_ = r;
}

double Viscosity::relax_spins(State& s, double dt) {
  const Model& m = m_;
  const std::size_t n = m.n;
  if (!s.has_rotation()) return 0;
  if (spin_rate_.empty()) {
    spin_rate_.assign(n, 0.0);
    for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t) {
      const double dx = m.X[j] - m.X[i], dy = m.Y[j] - m.Y[i], dz = m.Z[j] - m.Z[i];
      const double t = coefficient(i, j) * (dx * dx + dy * dy + dz * dz);
      spin_rate_[i] += t;
      spin_rate_[j] += t;
    });
    for (std::size_t i = 0; i < n; ++i) spin_rate_[i] /= m.mass[i] * m.dl * m.dl;
    spin_sums_.assign(9 * n, 0.0);
  }
  // Per particle: b = sum_j w r x v (3) and M = sum_j w r r^T (6: xx yy zz xy xz yz); r_ji x v_ji =
  // r_ij x v_ij and r_ji r_ji^T = r_ij r_ij^T, so each pair adds the same to both ends.
  std::fill(spin_sums_.begin(), spin_sums_.end(), 0.0);
  pairs_.run_rows([&](std::size_t i, std::uint64_t q0, std::uint64_t q1) {
    double a[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (auto q = q0; q < q1; ++q) {
      const std::size_t j = m.pairs.index[q];
      const double X = m.X[j] - m.X[i], Y = m.Y[j] - m.Y[i], Z = m.Z[j] - m.Z[i];
      const double w = mps_weight(std::sqrt(X * X + Y * Y + Z * Z), m.support);
      const double rx = s.x[j] - s.x[i], ry = s.y[j] - s.y[i], rz = s.z[j] - s.z[i];
      const double vx = s.vx[j] - s.vx[i], vy = s.vy[j] - s.vy[i], vz = s.vz[j] - s.vz[i];
      const double c[9] = {w * (ry * vz - rz * vy),
                           w * (rz * vx - rx * vz),
                           w * (rx * vy - ry * vx),
                           w * rx * rx,
                           w * ry * ry,
                           w * rz * rz,
                           w * rx * ry,
                           w * rx * rz,
                           w * ry * rz};
      double* o = &spin_sums_[9 * j];
      for (int k = 0; k < 9; ++k) a[k] += c[k], o[k] += c[k];
    }
    double* o = &spin_sums_[9 * i];
    for (int k = 0; k < 9; ++k) o[k] += a[k];
  });
  return sum_over_particles(n, [&](std::size_t i) {
    // sum_j w r x (W x r) = (tr M I - M) W: the rate W of the neighbourhood's rigid rotation solves
    // (tr M I - M) W = b, exact for a rigid rotation whatever the neighbourhood's shape (one-sided at a
    // surface); a neighbourhood on a line (the matrix nearly singular) leaves the spin alone.
    const double* p = &spin_sums_[9 * i];
    const double tr = p[3] + p[4] + p[5];
    Eigen::Matrix3d A;
    A << tr - p[3], -p[6], -p[7], -p[6], tr - p[4], -p[8], -p[7], -p[8], tr - p[5];
    if (!(tr > 0) || !(A.determinant() > 1e-6 * tr * tr * tr)) return 0.0;
    const Eigen::Vector3d W = A.inverse() * Eigen::Vector3d(p[0], p[1], p[2]);
    const double I = m.inertia_of(i), g = dt * spin_rate_[i];
    const double e0 = s.wx[i] * s.wx[i] + s.wy[i] * s.wy[i] + s.wz[i] * s.wz[i];
    s.wx[i] = (s.wx[i] + g * W[0]) / (1 + g);
    s.wy[i] = (s.wy[i] + g * W[1]) / (1 + g);
    s.wz[i] = (s.wz[i] + g * W[2]) / (1 + g);
    const double e1 = s.wx[i] * s.wx[i] + s.wy[i] * s.wy[i] + s.wz[i] * s.wz[i];
    return 0.5 * I * (e0 - e1);
  });
}

double Viscosity::add_forces(const State& s, Forces& f) const {
  const Model& m = m_;
  // Once per pair: f_i += c (v_j - v_i), f_j -= c (v_j - v_i); the pair's power c (v_j - v_i) . v_i
  // - c (v_j - v_i) . v_j = -c |v_j - v_i|^2.
  return pairs_.sum_rows<1>([&](std::size_t i, std::uint64_t q0, std::uint64_t q1, std::array<double, 1>& power) {
    double ax = 0, ay = 0, az = 0;
    for (auto q = q0; q < q1; ++q) {
      const std::size_t j = m.pairs.index[q];
      const double c = coefficient(i, j);
      const double dx = c * (s.vx[j] - s.vx[i]), dy = c * (s.vy[j] - s.vy[i]), dz = c * (s.vz[j] - s.vz[i]);
      ax += dx;
      ay += dy;
      az += dz;
      f.fx[j] -= dx;
      f.fy[j] -= dy;
      f.fz[j] -= dz;
      power[0] -= dx * (s.vx[j] - s.vx[i]) + dy * (s.vy[j] - s.vy[i]) + dz * (s.vz[j] - s.vz[i]);
    }
    f.fx[i] += ax;
    f.fy[i] += ay;
    f.fz[i] += az;
  })[0];
}

void Viscosity::implicit_update(State& s, double dt, double tolerance) {
  const Model& m = m_;
  const std::size_t n = m.n;
  if (!solver_ || dt != solver_dt_) {
    solver_ = std::make_shared<Solver>();
    auto& od = solver_->offdiag;
    auto& dg = solver_->diag;
    od.resize(m.pairs.entries());
    for_each_particle(n, [&](std::size_t i) {
      for (auto q = m.pairs.start[i]; q < m.pairs.start[i + 1]; ++q) od[q] = float(dt * coefficient(i, m.pairs.index[q]));
    });
    dg.assign(m.mass.begin(), m.mass.end());
    for_each_pair(m.pairs, [&](std::size_t i, std::size_t j, std::uint64_t q) {
      dg[i] += double(od[q]);
      dg[j] += double(od[q]);
    });
    for (auto* x : {&solver_->r, &solver_->p, &solver_->cy}) x->assign(3 * n, 0.0);
    solver_dt_ = dt;
  }
  const auto& od = solver_->offdiag;
  const auto& dg = solver_->diag;
  auto free_c = [&](std::size_t i, int c) { return !(m.fixed_mask[i] & (1u << c)); };
  auto& r = solver_->r;
  auto& p = solver_->p;
  auto& cy = solver_->cy;
  const std::vector<double>* comp[3] = {&s.vx, &s.vy, &s.vz};
  // The unknown x = dv, started from the change extrapolated from the last two steps' (the loading
  // changes smoothly from step to step: 7.8 -> 5.7 iterations per step on the seed scene, against
  // the last change alone), in the buffer of the older one: after the solve it is the last change.
  const bool warm = prev_dv_.size() == 3 * n, warm2 = warm && prev2_dv_.size() == 3 * n;
  auto& x = prev2_dv_;
  x.resize(3 * n);
  for_each_particle(n, [&](std::size_t i) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c);
      const double g = warm2 ? 2 * prev_dv_[k] - x[k] : warm ? prev_dv_[k] : 0.0;
      x[k] = free_c(i, c) ? g : 0.0;
    }
  });
  // cy = C y (the off-diagonal part, each pair once: gathered into row i, scattered into row j),
  // and the three dot products y . A y = sum_i diag_i y_i^2 - 2 sum_pairs dt c_ij y_i y_j, for a y
  // that is zero on the prescribed components. (A y)_k = diag y_k - cy_k on the free components;
  // whoever reads cy sets it back to zero.
  auto apply_dot = [&](const std::vector<double>& y) {
    return pairs_.sum_rows<3>([&](std::size_t i, std::uint64_t q0, std::uint64_t q1, std::array<double, 3>& acc) {
      const std::size_t ki = 3 * i;
      const double yx = y[ki], yy = y[ki + 1], yz = y[ki + 2];
      double sx = 0, sy = 0, sz = 0;
      for (auto q = q0; q < q1; ++q) {
        const std::size_t kj = 3 * std::size_t(m.pairs.index[q]);
        const double c = double(od[q]);
        sx += c * y[kj];
        sy += c * y[kj + 1];
        sz += c * y[kj + 2];
        cy[kj] += c * yx;
        cy[kj + 1] += c * yy;
        cy[kj + 2] += c * yz;
      }
      cy[ki] += sx;
      cy[ki + 1] += sy;
      cy[ki + 2] += sz;
      acc[0] += dg[i] * yx * yx - 2 * yx * sx;
      acc[1] += dg[i] * yy * yy - 2 * yy * sy;
      acc[2] += dg[i] * yz * yz - 2 * yz * sz;
    });
  };
  // (A y)_k from cy, which it clears.
  auto take_product = [&](std::size_t i, int c, const std::vector<double>& y) {
    const std::size_t k = 3 * i + std::size_t(c);
    const double a = free_c(i, c) ? dg[i] * y[k] - cy[k] : 0.0;
    cy[k] = 0;
    return a;
  };
  // r = M v* - A (v* + x0), p = D^-1 r; sums: r.z (3), r.r (3), b.b (3).
  for_each_particle(n, [&](std::size_t i) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c);
      p[k] = free_c(i, c) ? (*comp[c])[i] + x[k] : 0.0;
    }
  });
  apply_dot(p);
  const auto start = sums_over_particles<9>(n, [&](std::size_t i, std::array<double, 9>& acc) {
    const double inv_d = 1.0 / dg[i];
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = 3 * i + std::size_t(c), cc = std::size_t(c);
      const double b = free_c(i, c) ? m.mass[i] * (*comp[c])[i] : 0.0;
      r[k] = b - take_product(i, c, p);
      p[k] = r[k] * inv_d;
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
  auto converged = [&](const std::array<double, 3>& v) {
    bool all = true;
    for (int c = 0; c < 3; ++c) {
      done[std::size_t(c)] = v[std::size_t(c)] <= tol2 * std::max(bb[std::size_t(c)], 1e-300);
      all = all && done[std::size_t(c)];
    }
    return all;
  };
  int it = 0;
  const int max_it = 1000;
  // Three passes per iteration: C p with p . A p; x, r and the sums r . z, r . r; p = z + beta p
  // (z = D^-1 r recomputed rather than stored).
  for (; it < max_it && !converged(rr); ++it) {
    const auto pap = apply_dot(p);
    std::array<double, 3> alpha;
    for (int c = 0; c < 3; ++c)
      alpha[std::size_t(c)] = done[std::size_t(c)] || pap[std::size_t(c)] <= 0 ? 0.0 : rz[std::size_t(c)] / pap[std::size_t(c)];
    const auto upd = sums_over_particles<6>(n, [&](std::size_t i, std::array<double, 6>& acc) {
      const double inv_d = 1.0 / dg[i];
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c), cc = std::size_t(c);
        const double ap = take_product(i, c, p);
        x[k] += alpha[cc] * p[k];
        r[k] -= alpha[cc] * ap;
        acc[cc] += r[k] * r[k] * inv_d;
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
      const double inv_d = 1.0 / dg[i];
      for (int c = 0; c < 3; ++c) {
        const std::size_t k = 3 * i + std::size_t(c);
        p[k] = r[k] * inv_d + beta[std::size_t(c)] * p[k];
      }
    });
  }
  if (!converged(rr) || !std::isfinite(rr[0] + rr[1] + rr[2]))
    throw NumericalError("viscosity: the implicit velocity solve did not converge in " + std::to_string(max_it) +
                         " iterations (relative residual " +
                         std::to_string(std::sqrt(std::max({rr[0] / bb[0], rr[1] / bb[1], rr[2] / bb[2]}))) + ")");
  last_iterations_ = it;
  total_iterations_ += it;
  ++updates_;
  std::vector<double>* out[3] = {&s.vx, &s.vy, &s.vz};
  prev_dv_.swap(x);  // the solution is the last change; the last one becomes the one before
  last_dissipation_ = sum_over_particles(n, [&](std::size_t i) {
    double d = 0;
    for (int c = 0; c < 3; ++c) {
      // A prescribed component ends at rest (dv is zero there).
      const double dv = prev_dv_[3 * i + std::size_t(c)], nv = free_c(i, c) ? (*out[c])[i] + dv : 0.0;
      // Dissipated energy of this step: (M v_old - M v_new) . v_new
      d -= m.mass[i] * dv * nv;
      (*out[c])[i] = nv;
    }
    return d;
  });
}

}  // namespace lungmps::solver
