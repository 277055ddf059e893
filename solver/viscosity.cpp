#include "solver/viscosity.hpp"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <array>
#include <cmath>

#include "particles/error.hpp"

namespace lungmps::solver {

namespace {
constexpr double kD = 3.0;
using RowMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor>;
}  // namespace

// (M - dt C) is symmetric positive definite and well conditioned (its condition number is about
// 1 + dt nu |L|), so Eigen's Jacobi-preconditioned conjugate gradient, warm-started from the
// explicit velocity, converges in a few iterations; with a row-major matrix and both triangles
// Eigen runs its products on all OpenMP threads. One matrix per displacement component, because
// prescribed components differ.
struct Viscosity::Solver {
  std::array<RowMatrix, 3> A;
  std::array<Eigen::ConjugateGradient<RowMatrix, Eigen::Lower | Eigen::Upper>, 3> cg;
};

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
    for (int c = 0; c < 3; ++c) {
      std::vector<Eigen::Triplet<double>> t;
      t.reserve(m.nb.pairs() + n);
      for (std::size_t i = 0; i < n; ++i) {
        const bool fi = m.fixed_mask[i] & (1u << c);
        if (fi) { t.emplace_back(int(i), int(i), 1.0); continue; }
        double diag = m.mass[i];
        for (auto q = m.nb.start[i]; q < m.nb.start[i + 1]; ++q) {
          const std::size_t j = m.nb.index[q];
          const double cij = coefficient(i, j);
          diag += dt * cij;
          if (!(m.fixed_mask[j] & (1u << c))) t.emplace_back(int(i), int(j), -dt * cij);
        }
        t.emplace_back(int(i), int(i), diag);
      }
      auto& A = solver_->A[std::size_t(c)];
      A.resize(Eigen::Index(n), Eigen::Index(n));
      A.setFromTriplets(t.begin(), t.end());
      solver_->cg[std::size_t(c)].setTolerance(1e-9);
      solver_->cg[std::size_t(c)].setMaxIterations(1000);
      solver_->cg[std::size_t(c)].compute(A);
    }
    solver_dt_ = dt;
  }
  std::vector<double>* comp[3] = {&s.vx, &s.vy, &s.vz};
  double diss = 0;
  for (int c = 0; c < 3; ++c) {
    Eigen::VectorXd b = Eigen::VectorXd::Zero(Eigen::Index(n));
    for (std::size_t i = 0; i < n; ++i) b[long(i)] = (m.fixed_mask[i] & (1u << c)) ? 0.0 : m.mass[i] * (*comp[c])[i];
    Eigen::VectorXd guess = Eigen::VectorXd::Zero(Eigen::Index(n));
    for (std::size_t i = 0; i < n; ++i) guess[long(i)] = (m.fixed_mask[i] & (1u << c)) ? 0.0 : (*comp[c])[i];
    const Eigen::VectorXd v = solver_->cg[std::size_t(c)].solveWithGuess(b, guess);
    if (solver_->cg[std::size_t(c)].info() != Eigen::Success)
      throw NumericalError("viscosity: the implicit velocity solve did not converge (error " +
                           std::to_string(solver_->cg[std::size_t(c)].error()) + ")");
    for (std::size_t i = 0; i < n; ++i) {
      const double old = (*comp[c])[i];
      // Dissipated energy of this step: (M v_old - M v_new) . v_new
      diss += m.mass[i] * (old - v[long(i)]) * v[long(i)];
      (*comp[c])[i] = v[long(i)];
    }
  }
  last_dissipation_ = diss;
}

}  // namespace lungmps::solver
